use super::*;
use crate::analysis::instruments::default_instruments;

const SHIPPED: &str = include_str!("../../deploy/assets.toml");

fn day(s: &str) -> NaiveDate {
    NaiveDate::parse_from_str(s, "%Y-%m-%d").unwrap()
}

fn used(daq: Option<&str>, sensors: &[(Role, &str)]) -> Used {
    Used {
        stage: Some("FPS-01".into()),
        daq: daq.map(str::to_string),
        sensors: sensors.iter().map(|(r, s)| (*r, s.to_string())).collect(),
        unnamed: 0,
    }
}

#[test]
fn the_shipped_register_parses() {
    let a = from_toml_str(SHIPPED).unwrap();
    assert_eq!(a.stages.len(), 1);
    assert_eq!(a.stage("FPS-01").unwrap().serial, "FPS-2026-0001");
    assert_eq!(a.instruments.len(), 5);
    let daq = a.instrument("SIM-4432-0001").unwrap();
    assert_eq!(daq.kind, InstrumentKind::Usb4432);
    assert_eq!(daq.certificate.due, day("2027-06-01"));
    assert_eq!(daq.certificate.gain_accuracy, Some(0.0008));
}

#[test]
fn the_worst_sensor_figure_stands_for_every_sensor() {
    let a = from_toml_str(SHIPPED).unwrap();
    let u = used(
        Some("SIM-4432-0001"),
        &[
            (Role::Input, "ECL202-EX-0001"),
            (Role::X, "ECL202-EX-0002"),
            (Role::Y, "ECL202-EX-0003"),
        ],
    );
    let f = a.figures(&u, &default_instruments(), "built in");
    // 0001 states 0.004 and 0.0008, 0002 0.003 and 0.0009, 0003 0.003 and 0.0008:
    // the largest of each.
    assert_eq!(f.instruments.ecl202.sensitivity_tolerance, 0.004);
    assert_eq!(f.instruments.ecl202.linearity_fs, 0.0009);
    assert_eq!(f.instruments.usb4432.gain_accuracy, 0.0008);
    assert_eq!(f.instruments.usb4432.offset_accuracy_v, 0.0008);
    // Alignment and drift are no instrument certificate's.
    assert_eq!(f.instruments.alignment, default_instruments().alignment);
    assert_eq!(f.instruments.drift, default_instruments().drift);
    assert!(f.from_certificates);
    assert!(
        f.source.starts_with(
            "certificates EX-DAQ-2026-001 (SIM-4432-0001), EX-ECL-2026-011 (ECL202-EX-0001)"
        ),
        "{}",
        f.source
    );
    assert!(
        f.source.ends_with("alignment and drift from built in"),
        "{}",
        f.source
    );
}

#[test]
fn a_run_naming_nothing_keeps_the_built_in_figures() {
    let a = from_toml_str(SHIPPED).unwrap();
    let f = a.figures(&used(None, &[]), &default_instruments(), "built in");
    assert_eq!(f.instruments, default_instruments());
    assert_eq!(f.source, "built in");
    assert!(!f.from_certificates);
    // A DAQ alone: the sensors keep the built-in figures, and the source says so.
    let f = a.figures(
        &used(Some("SIM-4432-0001"), &[]),
        &default_instruments(),
        "built in",
    );
    assert_eq!(f.instruments.ecl202, default_instruments().ecl202);
    assert_eq!(f.instruments.usb4432.gain_accuracy, 0.0008);
    assert!(!f.from_certificates);
    assert!(f.source.contains("not in the register"), "{}", f.source);
}

#[test]
fn overdue_is_the_day_after_the_due_date() {
    let a = from_toml_str(SHIPPED).unwrap();
    let u = used(Some("SIM-4432-0001"), &[(Role::X, "ECL202-EX-0002")]);
    assert!(a.overdue(&u, day("2027-06-01")).is_empty());
    let o = a.overdue(&u, day("2027-06-02"));
    assert_eq!(o.len(), 1);
    assert_eq!(o[0].serial, "SIM-4432-0001");
    assert_eq!(
        o[0].to_string(),
        "instrument SIM-4432-0001 is overdue for calibration: its certificate EX-DAQ-2026-001 was due on 2027-06-01"
    );
    assert_eq!(a.overdue(&u, day("2027-06-03")).len(), 2);
}

#[test]
fn unknown_serials_and_wrong_kinds_are_named() {
    let a = from_toml_str(SHIPPED).unwrap();
    let e = a
        .check_known(&used(Some("NOPE"), &[]))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("the DAQ \"NOPE\" is not in the asset register"),
        "{e}"
    );
    let e = a
        .check_known(&used(None, &[(Role::X, "SIM-4432-0001")]))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("the x sensor \"SIM-4432-0001\" is a usb4432"),
        "{e}"
    );
    assert!(a
        .check_known(&used(Some("SIM-4432-0001"), &[(Role::X, "ECL202-EX-0002")]))
        .is_ok());
}

/// One register with `instrument` as its only instrument.
fn with(instrument: &str) -> String {
    format!("[lab]\nname = \"L\"\naddress = \"A\"\n[[instrument]]\n{instrument}")
}

const SENSOR: &str = "serial = \"S1\"\nkind = \"ecl202\"\nmodel = \"ECL202\"\n[instrument.certificate]\nnumber = \"N\"\nlab = \"C\"\n";

#[test]
fn a_certificate_states_the_figures_of_its_kind_and_only_those() {
    let ok = with(&format!(
        "{SENSOR}date = 2026-01-01\ndue = \"2027-01-01\"\nsensitivity_tolerance = 0.01\nlinearity_fs = 0.001\n"
    ));
    let a = from_toml_str(&ok).unwrap();
    assert_eq!(a.instruments[0].certificate.due, day("2027-01-01"));
    let cases = [
        ("date = 2026-01-01\ndue = 2027-01-01\nlinearity_fs = 0.001\n", "must state `sensitivity_tolerance`"),
        (
            "date = 2026-01-01\ndue = 2027-01-01\nsensitivity_tolerance = 0.01\nlinearity_fs = 0.001\ngain_accuracy = 0.001\n",
            "`gain_accuracy` is not a figure",
        ),
        (
            "date = 2026-01-01\ndue = 2027-01-01\nsensitivity_tolerance = -0.01\nlinearity_fs = 0.001\n",
            "`certificate.sensitivity_tolerance` = -0.01",
        ),
        (
            "date = 2026-01-01\ndue = 2027-01-01\nsensitivity_tolerance = nan\nlinearity_fs = 0.001\n",
            "sensitivity_tolerance",
        ),
        (
            "date = 2026-01-01\ndue = 2025-01-01\nsensitivity_tolerance = 0.01\nlinearity_fs = 0.001\n",
            "due (2025-01-01) before it was issued (2026-01-01)",
        ),
        (
            "date = 2026-02-30\ndue = 2027-01-01\nsensitivity_tolerance = 0.01\nlinearity_fs = 0.001\n",
            "date",
        ),
        (
            "date = \"2026-1-5\"\ndue = 2027-01-01\nsensitivity_tolerance = 0.01\nlinearity_fs = 0.001\n",
            "a date (YYYY-MM-DD)",
        ),
        (
            "date = 2026-01-01T10:00:00\ndue = 2027-01-01\nsensitivity_tolerance = 0.01\nlinearity_fs = 0.001\n",
            "without a time",
        ),
        ("date = 2026-01-01\ndue = 2027-01-01\nsensitivity_tolerance = 0.01\nlinearity_fs = 0.001\nextra = 1\n", "extra"),
    ];
    for (tail, want) in cases {
        let e = from_toml_str(&with(&format!("{SENSOR}{tail}")))
            .unwrap_err()
            .to_string();
        assert!(e.contains(want), "{tail}: {e}");
    }
}

#[test]
fn serials_and_stage_ids_are_unique_and_texts_are_set() {
    let one = format!(
        "{SENSOR}date = 2026-01-01\ndue = 2027-01-01\nsensitivity_tolerance = 0.01\nlinearity_fs = 0.001\n"
    );
    let twice = format!("{}\n[[instrument]]\n{one}", with(&one));
    let e = from_toml_str(&twice).unwrap_err().to_string();
    assert!(e.contains("instrument \"S1\" is listed twice"), "{e}");
    let e = from_toml_str("[lab]\nname = \"\"\naddress = \"A\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("lab.name"), "{e}");
    let e = from_toml_str("[lab]\nname = \"L\"\naddress = \"A\\u0007\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("control character"), "{e}");
    let stage = "[[stage]]\nid = \"S\"\nmodel = \"M\"\nserial = \"1\"\nowner = \"O\"\n";
    let e = from_toml_str(&format!(
        "[lab]\nname = \"L\"\naddress = \"A\"\n{stage}{stage}"
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("stage \"S\" is listed twice"), "{e}");
    assert!(from_toml_str("name = 1").is_err());
}

#[test]
fn an_unnamed_or_unknown_sensor_stands_at_the_built_in_figure() {
    let a = from_toml_str(SHIPPED).unwrap();
    let base = default_instruments();
    // The x sensor named (0.003, 0.0009), the input sensor not: its built-in 0.005
    // and 0.001 are the larger, so they are the run's.
    let mut u = used(Some("SIM-4432-0001"), &[(Role::X, "ECL202-EX-0002")]);
    u.unnamed = 1;
    let f = a.figures(&u, &base, "built in");
    assert_eq!(f.instruments.ecl202.sensitivity_tolerance, 0.005);
    assert_eq!(f.instruments.ecl202.linearity_fs, 0.001);
    assert!(!f.from_certificates);
    // An unknown serial likewise.
    let u = used(
        Some("SIM-4432-0001"),
        &[(Role::X, "ECL202-EX-0002"), (Role::Y, "NOT-IN-IT")],
    );
    let f = a.figures(&u, &base, "built in");
    assert_eq!(f.instruments.ecl202.sensitivity_tolerance, 0.005);
    // All named and known: the certificates' worst, below the built-in figure.
    let u = used(
        Some("SIM-4432-0001"),
        &[(Role::X, "ECL202-EX-0002"), (Role::Y, "ECL202-EX-0003")],
    );
    let f = a.figures(&u, &base, "built in");
    assert_eq!(f.instruments.ecl202.sensitivity_tolerance, 0.003);
    assert!(f.from_certificates);
}
