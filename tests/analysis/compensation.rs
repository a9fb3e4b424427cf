//! The compensation table round trip on the twin: a table made from one run, applied to
//! the commands of the twin's next run (another seed: new noise, repeatability and
//! drift draws, the same stage), must reduce that run's positioning error, measured
//! from the twin's truth, not assumed. And `replay --compensation` writes the file the
//! README describes, or says why not (exit 2).

use stagecal::align::CaptureConfig;
use stagecal::analysis::compensation::Table;
use stagecal::model::Direction;
use stagecal::pipeline::replay::replay_file;
use stagecal::report::compensation::run_table;
use stagecal::source::sim::{SimConfig, Simulation};
use std::path::Path;
use std::process::Command;

/// bidirectional-x's 8 targets (20–330 µm of input), 5 upward cycles, at 2048 S/s,
/// with a 2 µm bow (the preset's is 0.25 µm, below its 0.33 µm repeatability: a table
/// from 5 cycles could not be told from noise).
fn config(seed: u64, targets_um: Option<Vec<f64>>) -> SimConfig {
    let mut c = SimConfig::preset("bidirectional-x").unwrap();
    c.seed = seed;
    c.daq.sample_rate_hz = 2048.0;
    c.program.bidirectional = false;
    c.program.cycles = 5;
    c.stage.x.bow_um = 2.0;
    if let Some(t) = targets_um {
        c.program.targets_um = t;
    }
    c
}

/// The range over the targets of the mean (over cycles) deviation of the true settled
/// output from `wanted` (absolute µm, one per target, in target order): ISO 230-2's
/// systematic deviation range on the up approaches (any common offset cancels).
fn systematic_range(c: SimConfig, wanted: &[f64]) -> f64 {
    let sim = Simulation::new(c).unwrap();
    let truth = sim.truth();
    let targets = truth.config.program.targets();
    assert_eq!(targets.len(), wanted.len());
    let mut means = Vec::new();
    for (i, t) in targets.iter().enumerate() {
        let d: Vec<f64> = truth
            .points
            .iter()
            .filter(|p| p.direction == Direction::Up && (p.commanded_input_um - t).abs() < 1e-6)
            .map(|p| p.x_um - wanted[i])
            .collect();
        assert_eq!(d.len(), 5, "target {t}: {} up approaches", d.len());
        means.push(d.iter().sum::<f64>() / d.len() as f64);
    }
    let max = means.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let min = means.iter().cloned().fold(f64::INFINITY, f64::min);
    max - min
}

#[test]
fn the_table_reduces_the_next_runs_positioning_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("calibration.mcap");
    let (_, sim) =
        stagecal::pipeline::simulate::simulate_to(config(1, None), &file, false).unwrap();
    let first_x = sim.truth().points[0].x_um;
    let run = replay_file(&file, &CaptureConfig::default(), &|_| {}).unwrap();
    let table: Table = run_table(&run).unwrap();
    let origin = run.origin.clone().unwrap();
    assert_eq!(
        origin.commanded_input_um, 20.0,
        "bidirectional-x starts at 20 µm"
    );
    let ups: Vec<_> = table
        .rows
        .iter()
        .filter(|r| r.direction == Direction::Up)
        .collect();
    assert_eq!(ups.len(), 8);
    // Wanted: the reference line through the calibration's first point (absolute µm of
    // output, from the twin's truth of that point).
    let wanted: Vec<f64> = ups.iter().map(|r| first_x + r.wanted_output_um).collect();
    let plain: Vec<f64> = ups
        .iter()
        .map(|r| origin.commanded_input_um + r.target_input_um)
        .collect();
    let compensated: Vec<f64> = ups
        .iter()
        .map(|r| origin.commanded_input_um + r.command_input_um.expect("every row covered"))
        .collect();
    for seed in [2, 3] {
        let before = systematic_range(config(seed, Some(plain.clone())), &wanted);
        let after = systematic_range(config(seed, Some(compensated.clone())), &wanted);
        println!("seed {seed}: systematic deviation range {before:.3} µm plain, {after:.3} µm compensated");
        // The bow alone is 2 µm of range; what is left is the two runs' 5-cycle means
        // of a 0.33 µm repeatability (≈ 0.2 µm SD together) and the drift.
        assert!(before > 1.5, "seed {seed}: {before} µm without the table");
        assert!(
            after < before / 2.0,
            "seed {seed}: {after} µm with it, {before} µm without"
        );
    }
}

#[test]
fn replay_writes_the_table_or_says_why_not() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("comp.csv");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_stagecal"))
            .current_dir(root)
            .args(args)
            .output()
            .unwrap()
    };
    let o = run(&[
        "replay",
        "recordings/paper-x.mcap",
        "recordings/paper-y.mcap",
        "--compensation",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let csv = std::fs::read_to_string(&out).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(stagecal::report::compensation::HEADER));
    assert!(
        csv.contains("# axis x: recording recordings/paper-x.mcap"),
        "{csv}"
    );
    assert!(csv.contains("reference ratio 0.31"), "{csv}");
    let rows: Vec<&str> = csv.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(rows[0], stagecal::report::compensation::COLUMNS);
    // 32 up targets on each axis.
    assert_eq!(rows.len(), 1 + 64, "{csv}");
    for r in &rows[1..] {
        let f: Vec<&str> = r.split(',').collect();
        assert_eq!(f.len(), 10, "{r}");
        // correction = −deviation; deviation = mean − wanted (4 decimals each).
        let num = |i: usize| f[i].parse::<f64>().unwrap();
        assert!((num(5) + num(6)).abs() < 1e-9, "{r}");
        assert!((num(4) - num(7) - num(5)).abs() <= 1.5e-4, "{r}");
    }
    // Two runs of one axis: which should the table follow? Exit 2, nothing written.
    let again = dir.path().join("again.csv");
    let o = run(&[
        "replay",
        "recordings/paper-x.mcap",
        "recordings/paper-resolution-x.mcap",
        "--compensation",
        again.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(
            "two runs of axis x (recordings/paper-x.mcap, recordings/paper-resolution-x.mcap)"
        ),
        "{err}"
    );
    assert!(!again.exists());
    // The recording itself as the table (or the report): refused, exit 2, the recording
    // untouched (a careless user's `--compensation run.mcap`).
    let rec = dir.path().join("run.mcap");
    std::fs::copy(root.join("recordings/paper-x.mcap"), &rec).unwrap();
    let before = std::fs::read(&rec).unwrap();
    for flag in ["--compensation", "--out"] {
        let o = run(&["replay", rec.to_str().unwrap(), flag, rec.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{flag}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("refusing to overwrite what the command reads"),
            "{flag}: {err}"
        );
        assert!(
            std::fs::read(&rec).unwrap() == before,
            "{flag}: the recording changed"
        );
    }
}
