//! The unit tests of [`super`] (`source/sim/mod.rs`), in a file of their own so the code reads
//! in one sitting.

use super::*;

#[test]
fn mode_discretization_rings_at_its_frequency_and_settles() {
    // 500 Hz, ζ = 0.05, sampled at 100 kHz: a unit step overshoots by
    // exp(−πζ/sqrt(1−ζ²)) = 0.8546 at t = 1/(2 f_d) = 1.0013 ms.
    let m = Mode::new(500.0, 0.05, 1e-5);
    let mut st = [0.0, 0.0];
    let mut peak: f64 = 0.0;
    let mut t_peak = 0;
    for k in 0..200 {
        m.step(&mut st, 1.0);
        if st[0] > peak {
            peak = st[0];
            t_peak = k + 1;
        }
    }
    assert!((peak - 1.8546).abs() < 2e-3, "{peak}");
    assert!((t_peak as f64 * 1e-5 - 1.0013e-3).abs() < 2e-5, "{t_peak}");
    for _ in 0..100_000 {
        m.step(&mut st, 1.0);
    }
    assert!((st[0] - 1.0).abs() < 1e-9);
}

#[test]
fn frames_come_in_log_time_order_with_session_first() {
    let mut c = SimConfig::preset("paper-resolution-x").unwrap();
    c.program.sweep.count = 3;
    let sim = Simulation::new(c).unwrap();
    let total = sim.total_samples();
    let frames: Vec<Frame> = sim.collect();
    assert!(matches!(frames[0], Frame::Session { .. }));
    assert!(frames
        .windows(2)
        .all(|w| w[0].log_time() <= w[1].log_time()));
    let commands = frames
        .iter()
        .filter(|f| matches!(f, Frame::Command { .. }))
        .count();
    assert_eq!(commands, 3);
    let samples: u64 = frames
        .iter()
        .map(|f| match f {
            Frame::Block { block, .. } if block.channel == 1 => block.counts.len() as u64,
            _ => 0,
        })
        .sum();
    assert_eq!(samples, total);
}

#[test]
fn deterministic_for_a_seed() {
    let mut c = SimConfig::preset("paper-x").unwrap();
    c.program.sweep.count = 2;
    let a: Vec<Frame> = Simulation::new(c.clone()).unwrap().collect();
    let b: Vec<Frame> = Simulation::new(c.clone()).unwrap().collect();
    assert_eq!(a, b);
    c.seed = 2;
    let d: Vec<Frame> = Simulation::new(c).unwrap().collect();
    assert_ne!(a, d);
}

#[test]
fn sensor_serials_reach_the_header_and_bad_ones_are_refused() {
    let mut c = SimConfig::preset("paper-x").unwrap();
    c.session
        .sensor_serials
        .insert(Role::X, "ECL202-EX-0002".into());
    let sim = Simulation::new(c.clone()).unwrap();
    let x = sim
        .session()
        .channels
        .iter()
        .find(|ch| ch.role == Role::X)
        .unwrap();
    assert_eq!(x.sensor_serial.as_deref(), Some("ECL202-EX-0002"));
    let input = sim
        .session()
        .channels
        .iter()
        .find(|ch| ch.role == Role::Input)
        .unwrap();
    assert_eq!(input.sensor_serial, None);
    for (role, serial, want) in [
        (Role::X, "", "session.sensor_serials"),
        (Role::X, "a\u{7}b", "control character"),
        (Role::Aux, "S-1", "names a role the DAQ's channels"),
    ] {
        let mut bad = c.clone();
        bad.session.sensor_serials.insert(role, serial.into());
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains(want), "{role} {serial:?}: {e}");
    }
    let mut bad = c.clone();
    bad.session
        .sensor_serials
        .insert(Role::Y, "ECL202-EX-0002".into());
    assert!(bad
        .validate()
        .unwrap_err()
        .to_string()
        .contains("named for two channels"));
    let mut bad = c.clone();
    bad.session.stage_id = " ".into();
    assert!(bad
        .validate()
        .unwrap_err()
        .to_string()
        .contains("session.stage_id"));
}
