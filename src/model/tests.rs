//! The unit tests of [`super`] (`model/mod.rs`), in a file of their own so the code reads
//! in one sitting.

use super::*;

pub(crate) fn example_session() -> Session {
    serde_json::from_str(include_str!("../../tests/data/session_example.json")).unwrap()
}

#[test]
fn example_session_parses_and_validates() {
    let s = example_session();
    s.validate().unwrap();
    assert_eq!(s.axis, Axis::X);
    assert_eq!(s.channel_for(Role::Z).unwrap().channel, 3);
}

#[test]
fn scaling_rule() {
    let s = example_session();
    let ch = s.channel(1).unwrap();
    // 2^20 counts * 80/2^24 V * 25 um/V = 125 um, + 250 offset = 375 um.
    assert_eq!(s.scale(ch, 1 << 20), 375.0);
    assert_eq!(s.scale(ch, 0), 250.0);
    assert_eq!(ch.min_um(), 0.0);
    assert_eq!(ch.max_um(), 500.0);
}

#[test]
fn validation_rejects_duplicates_and_bad_numbers() {
    let mut s = example_session();
    s.channels[2].role = Role::X;
    assert_eq!(s.validate(), Err(SessionError::DuplicateRole(Role::X)));
    let mut s = example_session();
    s.daq.sample_rate_hz = 0.0;
    assert!(matches!(
        s.validate(),
        Err(SessionError::NotPositive { .. })
    ));
    let mut s = example_session();
    s.format = "stagecal/2".into();
    assert!(matches!(s.validate(), Err(SessionError::Format(_))));
}

#[test]
fn commanded_input() {
    let c = ScrewCommand {
        command_id: 7,
        axis: Axis::X,
        target_deg: 226.8,
        direction: Direction::Up,
        cycle: 0,
    };
    // 226.8 / 360 * 200 = 126 um.
    assert!((c.commanded_input_um(200.0) - 126.0).abs() < 1e-12);
}

#[test]
fn time_formatting() {
    // 1765620900 s = 2025-12-13T10:15:00Z.
    assert_eq!(
        fmt_time_ns(1_765_620_900_123_000_000),
        "2025-12-13T10:15:00.123Z"
    );
}

#[test]
fn session_ids_are_the_utc_start_to_the_second_and_the_program() {
    // 1765620900 s = 2025-12-13T10:15:00Z; the milliseconds are dropped.
    assert_eq!(
        session_id(1_765_620_900_123_000_000, "paper-x"),
        "2025-12-13T101500Z-paper-x"
    );
    assert_eq!(
        session_id(1_765_620_959_999_000_000, "targets"),
        "2025-12-13T101559Z-targets"
    );
}

#[test]
fn operator_and_notes_are_optional_and_round_trip() {
    // A format v1 header without them (every file written before they existed).
    let s = example_session();
    assert_eq!((s.operator.as_deref(), s.notes.as_deref()), (None, None));
    let json = serde_json::to_string(&s).unwrap();
    assert!(
        !json.contains("operator") && !json.contains("notes"),
        "{json}"
    );
    // With them: written, read back the same, line breaks kept.
    let mut s = example_session();
    s.operator = Some("A. Meier".into());
    s.notes = Some("Stage FPS-01 after re-clamping.\nRoom 20.4 °C.".into());
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(json["operator"], "A. Meier");
    assert_eq!(
        json["notes"],
        "Stage FPS-01 after re-clamping.\nRoom 20.4 °C."
    );
    let back: Session = serde_json::from_value(json).unwrap();
    back.validate().unwrap();
    assert_eq!(back, s);
}
