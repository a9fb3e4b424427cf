//! Every file a command or the daemon reads × every kind of hostile file (issue 27,
//! items 3, 7, 8, 9 and the trailing bytes of 13), one policy (`datadir::inputs`):
//! - configuration-type inputs are regular files of at most 1 MiB: `/dev/zero`, a FIFO
//!   nobody writes, a directory or a 1 MiB + 1 file is refused at once (exit 2) naming
//!   the file;
//! - recordings given by name never hang and never panic on a special file;
//! - a FIFO where the daemon scans (its recordings directory) blocks neither its start
//!   nor a listing;
//! - a chunk that declares more than the content limit uncompressed is refused from its
//!   header (no seconds of inflating zeros), on every reader;
//! - a damaged chunk (one flipped byte) never yields a wrong number: what replay reports
//!   of a damaged file is what it reports of the clean one, or less, never different;
//!   `recover` of a damaged file says so (exit 3) and its copy holds nothing after the
//!   damage;
//! - bytes after a recording's footer are damage, not ignored;
//! - a damaged summary section is said by every reader (exit 3), and replay's figures
//!   are those of the intact file.
//!
//! A new reader is covered by adding it to [`config_readers`] or [`recording_readers`].

use crate::adversarial;
use crate::common;

use adversarial::{mkfifo, run_within, s, text, with_path};

use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const PAPER_X: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/paper-x.mcap");
const SMALL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/recordings/paper-resolution-x.mcap"
);

/// Every command that reads a configuration-type file, with CFG for it.
fn config_readers() -> Vec<(&'static str, Vec<String>)> {
    vec![
        ("replay --config", s(&["replay", SMALL, "--config", "CFG"])),
        ("replay --stage", s(&["replay", SMALL, "--stage", "CFG"])),
        (
            "replay --instruments",
            s(&["replay", SMALL, "--instruments", "CFG"]),
        ),
        (
            "simulate --config",
            s(&[
                "simulate",
                "--preset",
                "paper-resolution-x",
                "--config",
                "CFG",
                "--out",
                "o.mcap",
            ]),
        ),
        (
            "acquire --config",
            s(&[
                "acquire",
                "--preset",
                "paper-resolution-x",
                "--speed",
                "1000",
                "--config",
                "CFG",
                "--out",
                "o.mcap",
            ]),
        ),
        ("model --stage", s(&["model", "--stage", "CFG"])),
        (
            "report --stage",
            s(&[
                "report",
                "--recordings",
                ".",
                "--data",
                "var",
                "--out",
                "out",
                "--stage",
                "CFG",
            ]),
        ),
        (
            "report --instruments",
            s(&[
                "report",
                "--recordings",
                ".",
                "--data",
                "var",
                "--out",
                "out",
                "--instruments",
                "CFG",
            ]),
        ),
        (
            "serve --config",
            s(&["serve", "--config", "CFG", "--bind", "127.0.0.1:0"]),
        ),
    ]
}

/// The hostile files a configuration path may be; each must be refused.
fn hostile_configs(dir: &Path) -> Vec<(&'static str, PathBuf)> {
    let fifo = dir.join("fifo.toml");
    mkfifo(&fifo);
    let big = dir.join("big.toml");
    let mut bytes = b"# padding\n".repeat(1 << 17);
    bytes.truncate((1 << 20) + 1);
    std::fs::write(&big, bytes).unwrap();
    let sub = dir.join("dir.toml");
    std::fs::create_dir(&sub).unwrap();
    let binary = dir.join("binary.toml");
    std::fs::write(&binary, [0xff, 0xfe, 0x00, 0x41]).unwrap();
    vec![
        ("/dev/zero", PathBuf::from("/dev/zero")),
        ("a FIFO nobody writes", fifo),
        ("1 MiB + 1 byte", big),
        ("a directory", sub),
        ("not UTF-8", binary),
    ]
}

#[test]
fn every_config_reader_refuses_every_hostile_file_at_once() {
    let mut failures = Vec::new();
    for (name, args) in config_readers() {
        let d = tempfile::tempdir().unwrap();
        for (what, path) in hostile_configs(d.path()) {
            let args = with_path(&args, "CFG", &path);
            let case = format!("{name} × {what}");
            match run_within(d.path(), &args, Duration::from_secs(20)) {
                Err(e) => failures.push(format!("{case}: {e}")),
                Ok(o) => {
                    let err = text(&o.stderr);
                    if o.status.code() != Some(2) {
                        failures.push(format!(
                            "{case}: exit {:?}, expected 2; stderr: {err}",
                            o.status.code()
                        ));
                    }
                    if !err.contains(&path.display().to_string()) {
                        failures.push(format!("{case}: the error does not name the file: {err}"));
                    }
                    if what.starts_with("1 MiB") && !err.contains("limit of 1048576 bytes") {
                        failures.push(format!("{case}: the error does not state the limit: {err}"));
                    }
                }
            }
            if what == "a FIFO nobody writes" {
                let t = std::fs::symlink_metadata(&path).unwrap().file_type();
                assert!(t.is_fifo());
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Every command that reads recordings by name, with REC for one.
fn recording_readers() -> Vec<(&'static str, Vec<String>)> {
    vec![
        ("info", s(&["info", "REC"])),
        (
            "info --format json",
            s(&["info", "--format", "json", "REC"]),
        ),
        ("replay", s(&["replay", "REC"])),
        ("recover", s(&["recover", "REC", "out.mcap"])),
    ]
}

#[test]
fn recordings_given_by_name_never_hang_or_panic_on_special_files() {
    let mut failures = Vec::new();
    for (name, args) in recording_readers() {
        let d = tempfile::tempdir().unwrap();
        let fifo = d.path().join("fifo.mcap");
        mkfifo(&fifo);
        let sub = d.path().join("dir.mcap");
        std::fs::create_dir(&sub).unwrap();
        let sock = d.path().join("sock.mcap");
        let _l = std::os::unix::net::UnixListener::bind(&sock).unwrap();
        for (what, path) in [
            ("a FIFO nobody writes", fifo.clone()),
            ("a directory", sub.clone()),
            ("a socket", sock.clone()),
            ("/dev/zero", PathBuf::from("/dev/zero")),
        ] {
            let args = with_path(&args, "REC", &path);
            let case = format!("{name} × {what}");
            match run_within(d.path(), &args, Duration::from_secs(20)) {
                Err(e) => failures.push(format!("{case}: {e}")),
                Ok(o) => {
                    let err = text(&o.stderr);
                    if o.status.code() != Some(2) || err.contains("panicked") {
                        failures.push(format!(
                            "{case}: exit {:?}, expected 2; stderr: {err}",
                            o.status.code()
                        ));
                    }
                }
            }
        }
        assert!(
            !d.path().join("out.mcap").exists(),
            "{name}: recover wrote from a special file"
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The first `n` records of an MCAP file (its magic included): the bytes before its
/// first chunk, and the byte offsets of its chunks.
fn chunks_of(bytes: &[u8]) -> (usize, Vec<(usize, usize)>) {
    let mut at = 8;
    let mut first = None;
    let mut chunks = Vec::new();
    while at + 9 <= bytes.len() {
        let op = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if at + 9 + len > bytes.len() {
            break;
        }
        if op == 0x06 {
            first.get_or_insert(at);
            chunks.push((at, 9 + len));
        }
        if op == 0x02 {
            break;
        }
        at += 9 + len;
    }
    (first.unwrap(), chunks)
}

/// A small file whose one chunk declares 2 GiB uncompressed: the bytes before the
/// first chunk of a real recording (its header, schemas, channels), then the bomb.
fn bomb(path: &Path) {
    let real = std::fs::read(SMALL).unwrap();
    let (first, _) = chunks_of(&real);
    let zeros = vec![0u8; 8 << 20];
    let data = zstd::encode_all(&zeros[..], 19).unwrap();
    let mut body = Vec::new();
    body.extend_from_slice(&0u64.to_le_bytes());
    body.extend_from_slice(&u64::MAX.to_le_bytes());
    body.extend_from_slice(&(2u64 << 30).to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes());
    body.extend_from_slice(&4u32.to_le_bytes());
    body.extend_from_slice(b"zstd");
    body.extend_from_slice(&(data.len() as u64).to_le_bytes());
    body.extend_from_slice(&data);
    let mut out = real[..first].to_vec();
    out.push(0x06);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(&body);
    std::fs::write(path, out).unwrap();
}

#[test]
fn a_chunk_declaring_gigabytes_is_refused_from_its_header_by_every_reader() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("bomb.mcap");
    bomb(&path);
    let mut failures = Vec::new();
    for (name, args) in recording_readers() {
        let args = with_path(&args, "REC", &path);
        let started = Instant::now();
        match run_within(d.path(), &args, Duration::from_secs(20)) {
            Err(e) => failures.push(format!("{name}: {e}")),
            Ok(o) => {
                // `info` says it in its report (stdout), the others on stderr.
                let err = text(&o.stderr) + &text(&o.stdout);
                let took = started.elapsed();
                // Refused from the header: well under a second of work; 5 s allows a
                // loaded machine (inflating 2 GiB took 25 to 30 s).
                if took > Duration::from_secs(5) {
                    failures.push(format!("{name}: took {took:?}"));
                }
                if !err.contains("2147483648 bytes uncompressed") || !err.contains("limit") {
                    failures.push(format!(
                        "{name}: exit {:?}; the error does not name the claim and the limit: {err}",
                        o.status.code()
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn replay_points(dir: &Path, path: &Path) -> (Option<i32>, Vec<serde_json::Value>, String) {
    let o = run_within(
        dir,
        &s(&["replay", "--format", "json", &path.display().to_string()]),
        Duration::from_secs(120),
    )
    .unwrap();
    let points = serde_json::from_slice::<serde_json::Value>(&o.stdout)
        .ok()
        .and_then(|v| v["runs"][0]["points"].as_array().cloned())
        .unwrap_or_default();
    (o.status.code(), points, text(&o.stderr))
}

/// The instance and its class: a 3,000,000-byte prefix of paper-x.mcap (read
/// as a stream: no summary) with one byte of a chunk flipped, at positions spread over
/// its chunks. The damaged chunk gives no message: replay reports exactly what it
/// reports of the prefix cut just before that chunk (the same points, to the last
/// digit), with a warning, never exit 0. A flipped byte never becomes a number.
#[test]
fn a_flipped_byte_in_a_chunk_never_becomes_a_number() {
    let d = tempfile::tempdir().unwrap();
    let full = std::fs::read(PAPER_X).unwrap();
    let prefix = &full[..3_000_000];
    let (_, chunks) = chunks_of(prefix);
    assert!(chunks.len() >= 3, "the prefix holds several chunks");
    let mut failures = Vec::new();
    for &(at, len) in &chunks {
        let cut = d.path().join("cut.mcap");
        std::fs::write(&cut, &prefix[..at]).unwrap();
        let (_, want, _) = replay_points(d.path(), &cut);
        for pos in [at + 40, at + len / 2, at + len - 5] {
            let mut bytes = prefix.to_vec();
            bytes[pos] ^= 0x20;
            let p = d.path().join("flipped.mcap");
            std::fs::write(&p, &bytes).unwrap();
            let (code, got, err) = replay_points(d.path(), &p);
            if got != want {
                failures.push(format!(
                    "byte {pos} (chunk at {at}): {} points, the prefix cut before the chunk {} (exit {code:?}; {err})",
                    got.len(),
                    want.len()
                ));
            }
            if code == Some(0) {
                failures.push(format!("byte {pos}: exit 0 for a damaged file ({err})"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The whole file with a chunk flipped: `replay` refuses it (the index path checks the
/// CRC); `recover` says the input is damaged (exit 3, not "already complete") and its
/// copy is a partial run, never one carrying the damaged values as complete.
#[test]
fn recover_of_a_damaged_file_says_so_and_keeps_only_what_is_sound() {
    let d = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(SMALL).unwrap();
    let (_, chunks) = chunks_of(&bytes);
    let (at, len) = chunks[chunks.len() / 2];
    bytes[at + len / 2] ^= 0x20;
    let p = d.path().join("flipped.mcap");
    std::fs::write(&p, &bytes).unwrap();
    let out = d.path().join("out.mcap");
    let o = run_within(
        d.path(),
        &s(&[
            "recover",
            &p.display().to_string(),
            &out.display().to_string(),
        ]),
        Duration::from_secs(60),
    )
    .unwrap();
    let err = text(&o.stderr);
    let said = text(&o.stdout);
    assert_eq!(o.status.code(), Some(3), "{said}{err}");
    assert!(!said.contains("already complete"), "{said}");
    assert!(err.contains("damaged"), "{err}");
    let (code, _, rerr) = replay_points(d.path(), &out);
    assert_eq!(code, Some(3), "the recovered copy is a partial run: {rerr}");
}

/// A second recording after the first's footer (a producer that sent two): damage, not
/// ignored. Read by name, it is not a complete recording; streamed, the session fails.
#[test]
fn bytes_after_the_footer_are_damage() {
    let d = tempfile::tempdir().unwrap();
    let one = std::fs::read(SMALL).unwrap();
    let mut two = one.clone();
    two.extend_from_slice(&one);
    let p = d.path().join("two.mcap");
    std::fs::write(&p, &two).unwrap();
    let o = run_within(
        d.path(),
        &s(&["info", "--format", "json", &p.display().to_string()]),
        Duration::from_secs(60),
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
    let complete = v[0]["complete"].as_bool();
    assert_ne!(
        complete,
        Some(true),
        "info calls it complete: {}",
        text(&o.stdout)
    );
    assert_ne!(o.status.code(), Some(0), "{}", text(&o.stderr));
}

/// A summary section with one byte flipped (its first record's opcode, a length byte,
/// a byte in its middle, its last byte), the data section whole: every reader by name
/// says so in the same words and exits 3 (a run of it is no cleaner than `info` says the
/// file is, and no worse: not partial, not truncated), replay's points are the intact
/// file's to the last digit, and `recover`'s copy is clean.
#[test]
fn a_damaged_summary_is_said_by_every_reader() {
    let d = tempfile::tempdir().unwrap();
    let intact = std::fs::read(SMALL).unwrap();
    let n = intact.len();
    // The footer ends the file before the 8-byte magic: summary start (8), summary
    // offset start (8), CRC (4); its record is 29 bytes with opcode and length.
    let start = u64::from_le_bytes(intact[n - 28..n - 20].try_into().unwrap()) as usize;
    let footer = n - 8 - 29;
    assert!(
        start > 0 && start < footer,
        "the file has a summary section"
    );
    let clean = d.path().join("clean.mcap");
    std::fs::write(&clean, &intact).unwrap();
    let (code, want, _) = replay_points(d.path(), &clean);
    assert_eq!(code, Some(0));
    assert!(!want.is_empty());
    let mut failures = Vec::new();
    for at in [start, start + 1, start + (footer - start) / 2, footer - 1] {
        let mut bytes = intact.clone();
        bytes[at] ^= 0x20;
        let p = d.path().join("summary.mcap");
        std::fs::write(&p, &bytes).unwrap();
        let _ = std::fs::remove_file(d.path().join("out.mcap"));
        for (name, args) in recording_readers() {
            let args = with_path(&args, "REC", &p);
            let o = run_within(d.path(), &args, Duration::from_secs(60)).unwrap();
            let err = text(&o.stderr);
            let out = text(&o.stdout);
            let case = format!("byte {at} (summary {start}..{footer}), {name}");
            if o.status.code() != Some(3) {
                failures.push(format!(
                    "{case}: exit {:?}, expected 3: {err}",
                    o.status.code()
                ));
            }
            let said = format!("{out}{err}");
            if !said.contains("summary section is damaged") {
                failures.push(format!(
                    "{case}: does not say the summary is damaged: {said}"
                ));
            }
            for wrong in [
                "PARTIAL",
                "truncated",
                "the rest is lost",
                "after the damage",
            ] {
                if said.contains(wrong) {
                    failures.push(format!("{case}: says {wrong:?}: {said}"));
                }
            }
        }
        // `recover`'s copy has a new summary: nothing left to say of it.
        let o = run_within(d.path(), &s(&["info", "out.mcap"]), Duration::from_secs(60)).unwrap();
        if o.status.code() != Some(0) {
            failures.push(format!(
                "byte {at}: recover's copy: info exit {:?}: {}",
                o.status.code(),
                text(&o.stderr)
            ));
        }
        let (_, got, err) = replay_points(d.path(), &p);
        if got != want {
            failures.push(format!(
                "byte {at}: replay's points differ from the intact file's: {err}"
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_with_bytes_after_its_footer_fails_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = common::config(dir.path());
    let server = common::start(&cfg).await;
    let addr = server.addr;
    let r = common::post(
        addr,
        "/api/v1/sessions",
        &serde_json::json!({"source": {"kind": "stream"}}),
    )
    .await;
    let id = r.json()["id"].as_str().unwrap().to_string();
    let one = std::fs::read(SMALL).unwrap();
    let mut two = one.clone();
    two.extend_from_slice(&one);
    let r = common::request(
        addr,
        "POST",
        &format!("/api/v1/sessions/{id}/stream"),
        &[("Content-Type", "application/x-mcap")],
        Some(&two),
    )
    .await;
    assert_eq!(r.status, 422, "{}", r.text());
    assert!(r.text().to_lowercase().contains("after"), "{}", r.text());
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fifo_in_the_recordings_directory_blocks_neither_start_nor_listing() {
    let d = common::process::dirs();
    std::fs::create_dir_all(&d.recordings).unwrap();
    mkfifo(&d.recordings.join("trap.mcap"));
    let mut daemon = common::process::serve(&d, "fifo").await;
    let threads = || -> u64 {
        std::fs::read_to_string(format!("/proc/{}/status", daemon.pid()))
            .unwrap()
            .lines()
            .find_map(|l| {
                l.strip_prefix("Threads:")
                    .map(|v| v.trim().parse().unwrap())
            })
            .unwrap()
    };
    let before = threads();
    for _ in 0..5 {
        let r = tokio::time::timeout(
            Duration::from_secs(10),
            common::get(daemon.addr, "/api/v1/recordings"),
        )
        .await
        .expect("GET /api/v1/recordings answers");
        assert_eq!(r.status, 200, "{}", r.text());
        assert!(
            !r.text().contains("trap.mcap"),
            "a FIFO listed as a recording: {}",
            r.text()
        );
    }
    let after = threads();
    assert!(
        after <= before + 2,
        "threads {before} -> {after}: requests parked on the FIFO"
    );
    daemon.signal("TERM");
    let st = daemon.wait(Duration::from_secs(30)).await;
    assert!(st.success(), "{st}: {}", daemon.log());
    assert!(std::fs::symlink_metadata(d.recordings.join("trap.mcap"))
        .unwrap()
        .file_type()
        .is_fifo());
    // The nightly report's scan of the same directory ends, and lists no FIFO.
    let o = run_within(
        &d.root,
        &s(&[
            "report",
            "--recordings",
            &d.recordings.display().to_string(),
            "--data",
            &d.root.join("var2").display().to_string(),
            "--out",
            &d.root.join("reports").display().to_string(),
        ]),
        Duration::from_secs(60),
    )
    .unwrap();
    assert!(!text(&o.stderr).contains("panicked"), "{}", text(&o.stderr));
}
