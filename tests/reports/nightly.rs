//! The nightly report end to end, on copies of the shipped recordings in a temporary
//! directory (their modification times set to fixed local times of 2026-12-13, so the
//! period `--date 2026-12-13` holds them wherever and whenever the test runs):
//!
//! - golden Markdown and JSON (`tests/golden/nightly-report.{md,json}`; the volatile
//!   fields — generation time, the period's instants with their zone offset, the
//!   directories, the files' times — are replaced by `<volatile>`).
//!   `UPDATE_GOLDEN=1 cargo test --test pipeline reports::nightly::` rewrites them;
//! - the page is well-formed XML (a strict checker below: tags nest, attributes are
//!   quoted, `&` starts an entity, one root), every SVG too, and each figure and table
//!   is there with its text alternative;
//! - the second report of the same files comes from the store;
//! - a night with no recording, a night with only an x run;
//! - a damaged store row: reported on the page and in `nightly.problems`, the report
//!   goes on;
//! - control-chart limits over a history of nights against hand-computed values, and
//!   an out-of-control night listed at the top of the page;
//! - `report.json` without `nightly` is valid report v1;
//! - `Reports::run_now` with `generate`, and `list_reports`.
//!
//! The tests are in `tests/reports/nightly/`: `xml` (the checker), `golden`, `page`, `nights`,
//! `trends`; the fixture they share is here.

use chrono::{Local, NaiveDate, NaiveTime};
use serde_json::Value;
use stagecal::nightly::period::local_at;
use stagecal::nightly::{generate, NightlyOptions, NightlySummary, Period};
use stagecal::store::{RunRow, Store};
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

const NIGHT: (i32, u32, u32) = (2026, 12, 13);

fn night() -> NaiveDate {
    NaiveDate::from_ymd_opt(NIGHT.0, NIGHT.1, NIGHT.2).unwrap()
}

/// The local time `h:m` of `date`.
fn local(date: NaiveDate, h: u32, m: u32) -> chrono::DateTime<Local> {
    local_at(&Local, date, NaiveTime::from_hms_opt(h, m, 0).unwrap())
}

/// A temporary recordings, data and reports directory.
struct Fixture {
    _dir: tempfile::TempDir,
    recordings: PathBuf,
    data: PathBuf,
    out: PathBuf,
}

/// The shipped recordings `names` copied into a fresh fixture, modified at 01:10,
/// 01:20, ... local time on the night (in the order given).
fn fixture(names: &[&str]) -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let recordings = dir.path().join("recordings");
    std::fs::create_dir_all(&recordings).unwrap();
    for (i, name) in names.iter().enumerate() {
        let dst = recordings.join(name);
        std::fs::copy(root().join("recordings").join(name), &dst).unwrap();
        set_mtime(&dst, local(night(), 1, 10 * (i as u32 + 1)));
    }
    Fixture {
        recordings,
        data: dir.path().join("var"),
        out: dir.path().join("reports"),
        _dir: dir,
    }
}

fn set_mtime(path: &Path, t: chrono::DateTime<Local>) {
    let f = std::fs::File::options().write(true).open(path).unwrap();
    f.set_modified(SystemTime::from(t)).unwrap();
}

fn options(fx: &Fixture) -> NightlyOptions {
    NightlyOptions::new(
        Period::day(&Local, night()),
        &fx.recordings,
        &fx.data,
        &fx.out,
    )
}

fn make(fx: &Fixture) -> NightlySummary {
    generate(&options(fx), None, &local(night(), 9, 0)).unwrap()
}

fn read(fx: &Fixture, file: &str) -> String {
    let p = fx.out.join("2026-12-13").join(file);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// With `NIGHTLY_PAGE_DIR` set, keeps a copy of the page as `$NIGHTLY_PAGE_DIR/NAME.html`
/// (to look at the pages of the special cases).
fn keep(fx: &Fixture, name: &str) {
    if let Some(dir) = std::env::var_os("NIGHTLY_PAGE_DIR") {
        let dst = PathBuf::from(dir).join(format!("{name}.html"));
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        std::fs::write(dst, read(fx, "index.html")).unwrap();
    }
}

fn json(fx: &Fixture) -> Value {
    serde_json::from_str(&read(fx, "report.json")).unwrap()
}

const SHIPPED: [&str; 3] = ["paper-x.mcap", "paper-y.mcap", "paper-resolution-x.mcap"];

fn ns(t: chrono::DateTime<Local>) -> u64 {
    t.timestamp_nanos_opt().unwrap() as u64
}

#[path = "nightly/xml.rs"]
mod xml;
use xml::{check_xml, svgs};
#[path = "nightly/golden.rs"]
mod golden;
#[path = "nightly/nights.rs"]
mod nights;
#[path = "nightly/page.rs"]
mod page;
#[path = "nightly/trends.rs"]
mod trends;
