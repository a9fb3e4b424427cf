//! A document's parts (`render::Part`: `replay --format csv`'s tables and ISO 230-2
//! figures) and the night's files, wherever they go: a file gets each part beside it
//! and no part of an earlier run stays there; a stream (a device, a FIFO, the
//! process's own stdout by any name) gets the whole document and nothing is made
//! beside it; a night remade with fewer files keeps none of the earlier ones and links
//! only what it wrote.

use crate::adversarial;

use adversarial::{mkfifo, run_within, s, sample, text};
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;
use std::time::Duration;

fn run(dir: &Path, args: &[String]) -> Output {
    run_within(dir, args, Duration::from_secs(120)).unwrap_or_else(|e| panic!("{args:?}: {e}"))
}

/// A bidirectional run (it has ISO 230-2 figures, so its CSV has all three parts), made
/// once.
fn bidirectional() -> &'static PathBuf {
    static REC: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &REC.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("bidi.mcap");
        let o = adversarial::bin()
            .args(["simulate", "--preset", "bidirectional-x", "--seed", "3"])
            .args(["--sample-rate", "2048", "--out"])
            .arg(&p)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o.stderr));
        (d, p)
    })
    .1
}

fn csv_to_stdout(rec: &Path) -> Vec<u8> {
    let o = run(
        Path::new("."),
        &s(&["replay", &rec.display().to_string(), "--format", "csv"]),
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let t = text(&o.stdout);
    assert!(
        t.contains("# ISO 230-2") || t.matches("\n\n").count() >= 2,
        "{t}"
    );
    o.stdout
}

/// Every name of a stream: each gets the whole document, exactly what standard output
/// gets, and no file is made beside it.
#[test]
fn a_stream_out_gets_the_whole_csv_and_nothing_is_made_beside_it() {
    let rec = bidirectional().display().to_string();
    let whole = csv_to_stdout(bidirectional());
    let dir = tempfile::tempdir().unwrap();
    for out in ["/dev/stdout", "/dev/fd/1", "/proc/self/fd/1"] {
        let o = run(
            dir.path(),
            &s(&["replay", &rec, "--format", "csv", "--out", out]),
        );
        assert_eq!(o.status.code(), Some(0), "--out {out}: {}", text(&o.stderr));
        assert_eq!(o.stdout, whole, "--out {out} is not the whole document");
        for suffix in ["-tables", "-iso230"] {
            let beside = format!("{out}{suffix}");
            assert!(!Path::new(&beside).exists(), "--out {out} made {beside}");
        }
    }
    // A device: nothing made in /dev.
    let o = run(
        dir.path(),
        &s(&["replay", &rec, "--format", "csv", "--out", "/dev/null"]),
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    for beside in ["/dev/null-tables", "/dev/null-iso230"] {
        let made = Path::new(beside).exists();
        let _ = std::fs::remove_file(beside);
        assert!(!made, "--out /dev/null made {beside}");
    }
    // A FIFO someone reads: the whole document through it, no file beside it.
    let fifo = dir.path().join("pipe");
    mkfifo(&fifo);
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(&fifo).unwrap())
    };
    let o = run(
        dir.path(),
        &s(&[
            "replay",
            &rec,
            "--format",
            "csv",
            "--out",
            &fifo.display().to_string(),
        ]),
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert_eq!(
        reader.join().unwrap(),
        whole,
        "the FIFO did not get the whole document"
    );
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["pipe"], "files made beside the FIFO");
}

/// `--force` replaces the whole output: a part the new run does not have goes, so an
/// earlier run's ISO 230-2 figures cannot pass for this run's.
#[test]
fn a_forced_csv_leaves_no_part_of_the_earlier_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("h.csv");
    let out_s = out.display().to_string();
    let first = run(
        dir.path(),
        &s(&[
            "replay",
            &bidirectional().display().to_string(),
            "--format",
            "csv",
            "--out",
            &out_s,
        ]),
    );
    assert_eq!(first.status.code(), Some(0), "{}", text(&first.stderr));
    let iso = dir.path().join("h-iso230.csv");
    assert!(iso.is_file(), "the bidirectional run has ISO 230-2 figures");
    // Without --force the earlier files stay and nothing is written.
    let paper = sample("paper-x.mcap").display().to_string();
    let refused = run(
        dir.path(),
        &s(&["replay", &paper, "--format", "csv", "--out", &out_s]),
    );
    assert_eq!(refused.status.code(), Some(2), "{}", text(&refused.stderr));
    assert!(iso.is_file());
    let forced = run(
        dir.path(),
        &s(&[
            "replay", &paper, "--format", "csv", "--out", &out_s, "--force",
        ]),
    );
    assert_eq!(forced.status.code(), Some(0), "{}", text(&forced.stderr));
    assert!(
        !iso.exists(),
        "h-iso230.csv of the earlier run is still beside this run's h.csv"
    );
    let tables = std::fs::read_to_string(dir.path().join("h-tables.csv")).unwrap();
    assert!(tables.contains("paper-x"), "{tables}");
}

/// A night remade with fewer files: the earlier run's other files go, and the page
/// links only the files written with it.
#[test]
fn a_night_remade_with_fewer_files_keeps_none_of_the_earlier_ones() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    std::fs::create_dir(&rec).unwrap();
    std::fs::copy(sample("paper-x.mcap"), rec.join("paper-x.mcap")).unwrap();
    let report = |formats: &str| {
        let o = run(
            dir.path(),
            &s(&[
                "report",
                "--recordings",
                "rec",
                "--data",
                "var",
                "--out",
                "reports",
                "--format",
                formats,
            ]),
        );
        assert!(
            matches!(o.status.code(), Some(0) | Some(3)),
            "{}",
            text(&o.stderr)
        );
    };
    report("md,json");
    let night = std::fs::read_dir(dir.path().join("reports"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    assert!(night.join("report.md").is_file() && night.join("report.json").is_file());
    report("html");
    let mut names: Vec<String> = std::fs::read_dir(&night)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["index.html"],
        "files of the earlier run stay beside the page"
    );
    let page = std::fs::read_to_string(night.join("index.html")).unwrap();
    for f in ["report.md", "report.json", "points.csv", "compensation.csv"] {
        assert!(
            !page.contains(&format!("href=\"{f}\"")),
            "the page links {f}, which this run did not write"
        );
    }
    report("html,compensation");
    let page = std::fs::read_to_string(night.join("index.html")).unwrap();
    assert!(
        page.contains("href=\"compensation.csv\""),
        "the page does not link compensation.csv"
    );
    assert!(!page.contains("href=\"report.md\""));
    // Every file: the page links each of the others.
    report("html,md,json,csv,compensation");
    let page = std::fs::read_to_string(night.join("index.html")).unwrap();
    for f in ["report.md", "report.json", "points.csv", "compensation.csv"] {
        assert!(
            page.contains(&format!("href=\"{f}\"")),
            "the page does not link {f}"
        );
    }
}

/// A bench flag out of its range is a bad flag (exit 2), as every other.
#[test]
fn bench_coverage_with_no_runs_is_a_bad_flag() {
    let o = run(Path::new("."), &s(&["bench", "coverage", "--runs", "0"]));
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
}
