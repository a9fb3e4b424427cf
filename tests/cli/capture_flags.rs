//! The capture flags: one `CaptureFlags` set, flattened into `replay` and `acquire`,
//! resolved over the `[capture]` section of `--config` and validated in one place.

use clap::Parser;
use stagecal::cli::{Cli, Command};

fn parse(args: &[&str]) -> Cli {
    Cli::try_parse_from(std::iter::once("stagecal").chain(args.iter().copied()))
        .unwrap_or_else(|e| panic!("{args:?}: {e}"))
}

#[test]
fn replay_and_acquire_take_the_same_capture_flags_over_the_config_file() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("capture.toml");
    std::fs::write(&config, "[capture]\nband_um = 0.07\ndwell_s = 0.2\n").unwrap();
    let c = config.to_str().unwrap();
    let flags = ["--config", c, "--dwell-s", "0.25", "--guard-s", "0.03"];
    let replay = parse(&[&["replay", "a.mcap"][..], &flags].concat());
    let acquire = parse(&[&["acquire", "--out", "b.mcap"][..], &flags].concat());
    let (Command::Replay(r), Command::Acquire(a)) = (replay.command, acquire.command) else {
        panic!("not replay and acquire");
    };
    let from_replay = r.capture.resolve(r.config.as_deref()).unwrap();
    let from_acquire = a.capture.resolve(a.config.as_deref()).unwrap();
    assert_eq!(from_replay, from_acquire);
    // The file's value where no flag is given, the flag's over the file's, the
    // default where neither says.
    assert_eq!(from_replay.band_um, 0.07);
    assert_eq!(from_replay.dwell_s, 0.25);
    assert_eq!(from_replay.guard_s, 0.03);
    let defaults = stagecal::align::CaptureConfig::default();
    assert_eq!(from_replay.window_s, defaults.window_s);
}

#[test]
fn an_invalid_capture_flag_is_refused_by_acquire_as_by_replay() {
    for cmd in [
        &["replay", "a.mcap"][..],
        &["acquire", "--out", "b.mcap"][..],
    ] {
        let cli = parse(&[cmd, &["--dwell-s=-1"]].concat());
        let flags = match &cli.command {
            Command::Replay(r) => &r.capture,
            Command::Acquire(a) => &a.capture,
            _ => unreachable!(),
        };
        let e = flags.resolve(None).unwrap_err();
        let msg = format!("{e:#}");
        assert!(msg.contains("dwell_s"), "{cmd:?}: {msg}");
        assert_eq!(stagecal::cli::exit_code(&e), 2, "{cmd:?}: {msg}");
    }
}
