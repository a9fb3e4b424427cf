//! Issue 11, finding 4: the physical bounds hold at every entry point of the command
//! line, before anything runs: `simulate --config` with a target past the input sensor's
//! span (it wrote 797 MB in 15 s and did not end), a program longer than a day, and
//! `acquire` with an absurd pace or rate. Each is refused with exit 2, names the field,
//! the value and the bound, and writes no file. (The daemon's entry points are in
//! tests/daemon/daemon_hardening.rs.)

use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_stagecal");

fn refused(args: &[&str], out: &Path, want: &[&str]) {
    let r = Command::new(BIN).args(args).output().unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
    for w in want {
        assert!(err.contains(w), "{args:?}: {err:?} should name {w:?}");
    }
    assert!(!out.exists(), "{args:?} wrote {}", out.display());
}

/// `simulate --config` of a file holding `toml`: refused as `refused` says.
fn simulate_refused(dir: &Path, toml: &str, want: &[&str]) {
    let cfg = dir.join("far.toml");
    std::fs::write(&cfg, toml).unwrap();
    let out = dir.join("far.mcap");
    let args = [
        "simulate",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    refused(&args, &out, want);
}

#[test]
fn simulate_refuses_targets_past_the_sensors_span_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate_refused(
        d,
        "[program]\ntargets_um = [0, 1e9]\n",
        &["program.targets_um = [1] = 1000000000", "-60 to 440 µm"],
    );
    // A sweep past the span, a program of more than a day, an absurd hold.
    simulate_refused(
        d,
        "[program.sweep]\nto_um = 450\n",
        &["program.sweep", "440"],
    );
    simulate_refused(
        d,
        "[operator]\nhold_s = 600\n[program]\ncycles = 5\n",
        &["program = 160 commands lasting", "at most 24 h"],
    );
    simulate_refused(
        d,
        "[operator]\nhold_s = 3.4e16\n",
        &["operator.hold_s = 3.4e16", "0.05 to 600 s"],
    );
}

#[test]
fn acquire_refuses_an_absurd_pace_or_rate_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a.mcap");
    let o = out.to_str().unwrap();
    refused(
        &["acquire", "--speed", "0", "--out", o],
        &out,
        &["--speed = 0", "0.1 to 1000"],
    );
    refused(
        &["acquire", "--speed", "1e9", "--out", o],
        &out,
        &["--speed = 1000000000"],
    );
    refused(
        &["acquire", "--sample-rate", "1e7", "--out", o],
        &out,
        &["--sample-rate = 10000000", "2048 to 102400"],
    );
}

/// Capture parameters far past any calibration's need are refused before a sample is
/// read, naming the parameter, the value as typed and the bound: `--window-s 1e300` once
/// overflowed the aligner's sample counts (a panic in a debug build, wrapped counts in a
/// release one).
#[test]
fn replay_refuses_absurd_capture_parameters() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.json");
    let o = out.to_str().unwrap();
    let rec = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/paper-x.mcap");
    for (flag, value, want) in [
        (
            "--window-s",
            "1e300",
            "capture.window_s = 1e300: must be at most 10 s",
        ),
        (
            "--dwell-s",
            "61",
            "capture.dwell_s = 61: must be at most 60 s",
        ),
        (
            "--timeout-s",
            "1e20",
            "capture.timeout_s = 1e20: must be at most 3600 s",
        ),
        ("--band-um", "1e-300", ""),
    ] {
        if want.is_empty() {
            // Tiny but positive is legal (the band then follows the noise).
            let r = Command::new(BIN)
                .args(["replay", flag, value, "--format", "json", "--out", o, rec])
                .output()
                .unwrap();
            assert!(r.status.code() != Some(2), "{flag} {value}: {r:?}");
            std::fs::remove_file(&out).unwrap();
            continue;
        }
        refused(
            &["replay", flag, value, "--format", "json", "--out", o, rec],
            &out,
            &[want],
        );
    }
}
