//! Every command that writes × every kind of OUT (issue 27, items 1 and 5), one policy
//! (`datadir::outputs`): a new path, a regular file or a link to one is written whole;
//! a character device or a FIFO someone reads is written in place and stays what it
//! is; a FIFO nobody reads, a directory or a socket is refused at once (exit 2) and left
//! as it was. And every command's outputs are distinct from each other and from its
//! inputs, checked before anything is written.
//!
//! An output that is already a file (a regular file, a link to one) is replaced only
//! with `--force` (issue 28, item 15): without it every writer refuses it (exit 2,
//! naming it and `--force`) and leaves it as it was.
//!
//! A new writer is covered by adding it to [`writers`]; a new kind of path by adding it
//! to [`Kind`].

use crate::adversarial;

use adversarial::{is_root, mkfifo, run_within, s, text, with_path};
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// Runs the binary; a command that has not ended after two minutes is killed and the
/// test fails naming it (a writer must never wait on its output, a FIFO's reader
/// included).
fn run(dir: &Path, args: &[String]) -> Output {
    run_within(dir, args, Duration::from_secs(120)).unwrap_or_else(|e| panic!("{args:?}: {e}"))
}

/// A small recording (paper-resolution-x at 2048 S/s) and a truncated copy of it, made
/// once for the whole file.
fn inputs() -> &'static (PathBuf, PathBuf) {
    static INPUTS: OnceLock<(tempfile::TempDir, PathBuf, PathBuf)> = OnceLock::new();
    let (_, full, cut) = INPUTS.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        let full = d.path().join("small.mcap");
        let o = adversarial::bin()
            .args(["simulate", "--preset", "paper-resolution-x", "--seed", "4"])
            .args(["--sample-rate", "2048", "--out"])
            .arg(&full)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o.stderr));
        let bytes = std::fs::read(&full).unwrap();
        let cut = d.path().join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
        (d, full, cut)
    });
    // The tuple without the directory guard.
    static PATHS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    PATHS.get_or_init(|| (full.clone(), cut.clone()))
}

/// One writer: a name and its arguments with `OUT` standing for the output.
struct Writer {
    name: &'static str,
    args: Vec<String>,
}

/// Every command that writes a file, with OUT for the path under test.
fn writers() -> Vec<Writer> {
    let (full, cut) = inputs();
    let full = full.display().to_string();
    let cut = cut.display().to_string();
    vec![
        Writer {
            name: "replay --out",
            args: s(&["replay", &full, "--out", "OUT"]),
        },
        Writer {
            name: "replay --format csv --out",
            args: s(&["replay", &full, "--format", "csv", "--out", "OUT"]),
        },
        Writer {
            name: "replay --compensation",
            args: s(&[
                "replay",
                &full,
                "--out",
                "/dev/null",
                "--compensation",
                "OUT",
            ]),
        },
        Writer {
            name: "simulate --out",
            args: s(&[
                "simulate",
                "--preset",
                "paper-resolution-x",
                "--sample-rate",
                "2048",
                "--out",
                "OUT",
            ]),
        },
        Writer {
            name: "simulate --truth",
            args: s(&[
                "simulate",
                "--preset",
                "paper-resolution-x",
                "--sample-rate",
                "2048",
                "--out",
                "/dev/null",
                "--truth",
                "OUT",
            ]),
        },
        Writer {
            name: "recover",
            args: s(&["recover", &cut, "OUT"]),
        },
        Writer {
            name: "acquire --out",
            args: s(&[
                "acquire",
                "--preset",
                "paper-resolution-x",
                "--sample-rate",
                "2048",
                "--speed",
                "1000",
                "--out",
                "OUT",
            ]),
        },
    ]
}

/// What the output path is before the command runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    New,
    Regular,
    SymlinkToFile,
    Directory,
    FifoRead,
    FifoUnread,
    CharDevice,
    Socket,
}

const KINDS: [Kind; 8] = [
    Kind::New,
    Kind::Regular,
    Kind::SymlinkToFile,
    Kind::Directory,
    Kind::FifoRead,
    Kind::FifoUnread,
    Kind::CharDevice,
    Kind::Socket,
];

/// Makes the path of `kind` in `dir`; returns it, and what keeps it alive (a reader of
/// a FIFO, a listening socket).
fn make(dir: &Path, kind: Kind) -> (PathBuf, Option<Box<dyn std::any::Any>>) {
    let p = dir.join("out.file");
    let keep: Option<Box<dyn std::any::Any>> = match kind {
        Kind::New => None,
        Kind::Regular => {
            std::fs::write(&p, "old contents").unwrap();
            None
        }
        Kind::SymlinkToFile => {
            let target = dir.join("target.file");
            std::fs::write(&target, "old contents").unwrap();
            std::os::unix::fs::symlink(&target, &p).unwrap();
            None
        }
        Kind::Directory => {
            std::fs::create_dir(&p).unwrap();
            None
        }
        Kind::FifoRead | Kind::FifoUnread => {
            mkfifo(&p);
            if kind == Kind::FifoRead {
                // A reader that drains the FIFO until its writer closes it.
                let child = Command::new("cat")
                    .arg(&p)
                    .stdout(std::fs::File::create(dir.join("fifo.read")).unwrap())
                    .spawn()
                    .unwrap();
                // Let it open the FIFO before the command does.
                std::thread::sleep(Duration::from_millis(200));
                Some(Box::new(child))
            } else {
                None
            }
        }
        Kind::CharDevice => {
            // A null device node of our own (as root), so a regression never touches the
            // machine's /dev/null; without root the real one, which then cannot be
            // replaced anyway.
            if is_root() {
                let st = Command::new("mknod")
                    .arg(&p)
                    .args(["c", "1", "3"])
                    .status()
                    .unwrap();
                assert!(st.success());
                std::fs::set_permissions(&p, std::os::unix::fs::PermissionsExt::from_mode(0o666))
                    .unwrap();
                None
            } else {
                std::os::unix::fs::symlink("/dev/null", &p).unwrap();
                None
            }
        }
        Kind::Socket => Some(Box::new(
            std::os::unix::net::UnixListener::bind(&p).unwrap(),
        )),
    };
    (p, keep)
}

#[test]
fn every_writer_and_every_kind_of_out_follow_one_policy() {
    let mut failures = Vec::new();
    for w in writers() {
        for kind in KINDS {
            let d = tempfile::tempdir().unwrap();
            let (p, keep) = make(d.path(), kind);
            let mut args = with_path(&w.args, "OUT", &p);
            let case = format!("{} × {kind:?}", w.name);
            if matches!(kind, Kind::Regular | Kind::SymlinkToFile) {
                // Without --force: refused, named, and left as it was.
                let o = run(d.path(), &args);
                let err = text(&o.stderr);
                let kept = std::fs::read(&p).is_ok_and(|b| b == b"old contents")
                    && (kind == Kind::Regular
                        || std::fs::symlink_metadata(&p).is_ok_and(|m| m.file_type().is_symlink()));
                if o.status.code() != Some(2) || !kept {
                    failures.push(format!(
                        "{case} without --force: exit {:?}, kept {kept} (expected 2 and the file as it was)\n  stderr: {err}",
                        o.status.code()
                    ));
                }
                if !(err.contains(&p.display().to_string()) && err.contains("--force")) {
                    failures.push(format!(
                        "{case} without --force: the refusal does not name the path and --force\n  stderr: {err}"
                    ));
                }
                args.push("--force".into());
            }
            let o = run(d.path(), &args);
            let code = o.status.code();
            let err = text(&o.stderr);
            let meta = std::fs::symlink_metadata(&p);
            let mut fail = |why: String| failures.push(format!("{case}: {why}\n  stderr: {err}"));
            if err.contains("panicked") {
                fail("panicked".into());
            }
            match kind {
                Kind::New | Kind::Regular | Kind::SymlinkToFile => {
                    if !matches!(code, Some(0) | Some(3)) {
                        fail(format!("exit {code:?}, expected 0 or 3"));
                    }
                    let fresh = std::fs::metadata(&p).is_ok_and(|m| m.is_file() && m.len() > 0)
                        && std::fs::read(&p).is_ok_and(|b| b != b"old contents");
                    if !fresh {
                        fail("the output is not a new, non-empty regular file".into());
                    }
                    if kind == Kind::SymlinkToFile
                        && !meta.as_ref().is_ok_and(|m| m.file_type().is_symlink())
                    {
                        fail("the symbolic link was replaced by a file".into());
                    }
                }
                Kind::FifoRead | Kind::CharDevice => {
                    if !matches!(code, Some(0) | Some(3)) {
                        fail(format!("exit {code:?}, expected 0 or 3"));
                    }
                    let t = std::fs::symlink_metadata(&p).unwrap().file_type();
                    let still = if kind == Kind::FifoRead {
                        t.is_fifo()
                    } else {
                        t.is_char_device() || t.is_symlink()
                    };
                    if !still {
                        fail(format!("the node became {t:?}"));
                    }
                }
                Kind::FifoUnread | Kind::Directory | Kind::Socket => {
                    if code != Some(2) {
                        fail(format!("exit {code:?}, expected 2 (refused)"));
                    }
                    let t = std::fs::symlink_metadata(&p).unwrap().file_type();
                    let still = match kind {
                        Kind::FifoUnread => t.is_fifo(),
                        Kind::Directory => t.is_dir(),
                        _ => t.is_socket(),
                    };
                    if !still {
                        fail(format!("the node became {t:?}"));
                    }
                    if !err.contains(&p.display().to_string()) {
                        fail("the refusal does not name the path".into());
                    }
                }
            }
            if let Some(k) = keep {
                if let Ok(mut child) = k.downcast::<std::process::Child>() {
                    // The reader ends when the writer closes the FIFO.
                    let until = Instant::now() + Duration::from_secs(10);
                    while child.try_wait().unwrap().is_none() && Instant::now() < until {
                        std::thread::sleep(Duration::from_millis(20));
                    }
                    let _ = child.kill();
                    let _ = child.wait();
                    let got = std::fs::read(d.path().join("fifo.read")).unwrap_or_default();
                    const MAGIC: &[u8] = b"\x89MCAP0\r\n";
                    if got.starts_with(MAGIC) && !got.ends_with(MAGIC) {
                        failures.push(format!(
                            "{case}: the FIFO's reader got a recording without its end ({} bytes)",
                            got.len()
                        ));
                    }
                    if got.is_empty() && matches!(code, Some(0) | Some(3)) {
                        failures.push(format!("{case}: the FIFO's reader got nothing"));
                    }
                }
            }
            // Nothing left beside the output (no temporary file in the directory).
            let left: Vec<_> = std::fs::read_dir(d.path())
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .filter(|n| {
                    n != "out.file"
                        && n != "target.file"
                        && n != "fifo.read"
                        && !n.starts_with("out-")
                })
                .collect();
            if !left.is_empty() {
                failures.push(format!("{case}: left beside it: {left:?}"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Each command's outputs that would overwrite another output or an input: refused
/// with exit 2 naming both, before anything is written (no file created, none changed).
#[test]
fn no_output_overwrites_another_or_an_input() {
    let (full, _) = inputs();
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let rec = dir.join("r.mcap");
    std::fs::copy(full, &rec).unwrap();
    let tables_input = dir.join("r-tables.csv");
    std::fs::copy(full, &tables_input).unwrap();
    let cfg = dir.join("c.toml");
    std::fs::write(&cfg, "").unwrap();
    let link = dir.join("hard.mcap");
    std::fs::hard_link(&rec, &link).unwrap();
    let p = |n: &str| dir.join(n).display().to_string();
    let r = rec.display().to_string();
    let cases: Vec<(&str, Vec<String>)> = vec![
        (
            "replay --out F --compensation F",
            s(&["replay", &r, "--out", &p("F"), "--compensation", &p("F")]),
        ),
        (
            "replay --out F --compensation ./F",
            s(&[
                "replay",
                &r,
                "--out",
                &p("F"),
                "--compensation",
                &format!("{}/./F", dir.display()),
            ]),
        ),
        (
            "replay csv --out z.csv --compensation z-tables.csv",
            s(&[
                "replay",
                &r,
                "--format",
                "csv",
                "--out",
                &p("z.csv"),
                "--compensation",
                &p("z-tables.csv"),
            ]),
        ),
        (
            "replay csv --out z.csv --compensation z-iso230.csv",
            s(&[
                "replay",
                &r,
                "--format",
                "csv",
                "--out",
                &p("z.csv"),
                "--compensation",
                &p("z-iso230.csv"),
            ]),
        ),
        (
            "replay r-tables.csv --format csv --out r.csv",
            s(&[
                "replay",
                &tables_input.display().to_string(),
                "--format",
                "csv",
                "--out",
                &p("r.csv"),
            ]),
        ),
        ("replay X --out X", s(&["replay", &r, "--out", &r])),
        (
            "replay X --out hard link of X",
            s(&["replay", &r, "--out", &link.display().to_string()]),
        ),
        (
            "replay X --compensation X",
            s(&["replay", &r, "--compensation", &r]),
        ),
        (
            "replay --out C --config C",
            s(&[
                "replay",
                &r,
                "--out",
                &cfg.display().to_string(),
                "--config",
                &cfg.display().to_string(),
            ]),
        ),
        (
            "replay --out C --stage C",
            s(&[
                "replay",
                &r,
                "--out",
                &cfg.display().to_string(),
                "--stage",
                &cfg.display().to_string(),
            ]),
        ),
        (
            "replay --compensation C --instruments C",
            s(&[
                "replay",
                &r,
                "--compensation",
                &cfg.display().to_string(),
                "--instruments",
                &cfg.display().to_string(),
            ]),
        ),
        (
            "simulate --out S --truth S",
            s(&[
                "simulate",
                "--preset",
                "paper-resolution-x",
                "--out",
                &p("S.mcap"),
                "--truth",
                &p("S.mcap"),
            ]),
        ),
        (
            "simulate --out C --config C",
            s(&[
                "simulate",
                "--preset",
                "paper-resolution-x",
                "--out",
                &cfg.display().to_string(),
                "--config",
                &cfg.display().to_string(),
            ]),
        ),
        (
            "recover IN hard link of IN",
            s(&["recover", &r, &link.display().to_string()]),
        ),
        (
            "acquire --out C --config C",
            s(&[
                "acquire",
                "--preset",
                "paper-resolution-x",
                "--out",
                &cfg.display().to_string(),
                "--config",
                &cfg.display().to_string(),
            ]),
        ),
    ];
    let snapshot = || {
        let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                (
                    e.file_name().to_string_lossy().into_owned(),
                    std::fs::read(e.path()).unwrap_or_default(),
                )
            })
            .collect();
        v.sort();
        v
    };
    let before = snapshot();
    let mut failures = Vec::new();
    for (name, args) in cases {
        let o = run(dir, &args);
        let err = text(&o.stderr);
        if o.status.code() != Some(2) {
            failures.push(format!(
                "{name}: exit {:?}, expected 2\n  stderr: {err}",
                o.status.code()
            ));
        }
        if !(err.contains("is also") || err.contains("is the input")) {
            failures.push(format!(
                "{name}: the refusal does not say what clashes: {err}"
            ));
        }
        if snapshot() != before {
            failures.push(format!(
                "{name}: a file was written or changed before the refusal"
            ));
            // Put the directory back for the next case.
            for e in std::fs::read_dir(dir).unwrap() {
                let e = e.unwrap();
                let n = e.file_name().to_string_lossy().into_owned();
                if !before.iter().any(|(b, _)| *b == n) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
            for (n, bytes) in &before {
                std::fs::write(dir.join(n), bytes).unwrap();
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
