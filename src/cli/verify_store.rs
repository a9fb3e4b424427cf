//! `stagecal verify --store DATA_DIR`: the daemon's record checked as it is (read-only),
//! one line per check, and a `not checked` line for each check it could not make:
//! - the audit log's hash chain, and with `--expect` that it still holds a hash kept
//!   from before (a chain alone cannot show its newest entries cut);
//! - each issued certificate: its PDF against its row's SHA-256, the row against the
//!   facts the PDF embeds (number, recordings, revisions, signer, replaces), the row and
//!   the log's record of its issue against each other both ways, and the analysis
//!   revisions it names held by the store;
//! - the users against the log's record of each change of users (`users`);
//! - each recording's revisions numbered without a gap, its stored run its newest;
//! - with the daemon's configuration (`--config`): each certified recording's bytes
//!   against the SHA-256 its certificate states, each revision a certificate names
//!   against its recording analysed again with the certificate's capture settings,
//!   and each stored run's newest revision against its recording analysed again with
//!   the capture settings the revision was made with (the configuration's for a
//!   revision that kept none). A revision another stagecal version made that this one
//!   analyses otherwise is `not checked`, not `DIFFERS`: versions may analyse
//!   differently by design.
//!
//! A run's report names the recording by the path it was read from; two analyses are
//! compared with that path set to the recording's file name, so that a store or a
//! recordings directory moved (or named relatively) compares all the same.
//!
//! Over 600 lines: one function per kind of record checked, all writing the same
//! [`Said`] lines and sharing the [`Daemon`]'s analyses; apart, they would pass both
//! between files for no reader's gain.

use super::verify::said_with;
use compare::{another_version, as_named, as_value_text, columns, json_difference};

mod compare;
mod users;
use crate::certificate::{self, verify};
use crate::outcome::{Outcome, Unusable};
use crate::store::{audit, AuditEntry, CertificateRow, RunRevision, Store};
use sha2::Digest;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// One check: whether it holds, and the line that says what was checked.
type Line = (bool, String);

/// The lines said so far: checks, and what could not be checked.
#[derive(Default)]
struct Said {
    lines: Vec<Line>,
    unchecked: Vec<String>,
}

impl Said {
    fn holds(&mut self, line: String) {
        self.lines.push((true, line));
    }
    fn differs(&mut self, line: String) {
        self.lines.push((false, line));
    }
    fn check(&mut self, ok: bool, line: String) {
        self.lines.push((ok, line));
    }
    fn unchecked(&mut self, line: String) {
        self.unchecked.push(line);
    }
}

/// What the daemon's configuration names: its recordings directory and the capture
/// settings it analyses with.
struct Daemon {
    recordings: PathBuf,
    capture: crate::align::CaptureConfig,
    /// Each recording analysed again, by name and the capture settings' JSON.
    again: HashMap<(String, String), Result<String, String>>,
}

impl Daemon {
    /// The recording's path, when it is a regular file of the recordings directory
    /// (else the sentence a `not checked` line says).
    fn path(&self, name: &str) -> Result<PathBuf, String> {
        let path = self.recordings.join(name);
        if crate::datadir::inputs::is_own_regular(&path) {
            Ok(path)
        } else {
            Err(format!(
                "{name} is not a regular file of {} (archived and removed, deleted, or replaced by a link)",
                self.recordings.display()
            ))
        }
    }

    /// `name` analysed again with `capture` as the daemon stores a run (a recovered
    /// run's mark kept when `recovered`), its recording named by its file name.
    fn analysed(
        &mut self,
        name: &str,
        path: &Path,
        capture: &crate::align::CaptureConfig,
        recovered: bool,
    ) -> Result<String, String> {
        let key = (
            name.to_string(),
            serde_json::to_string(capture).unwrap_or_default(),
        );
        let made = self
            .again
            .entry(key)
            .or_insert_with(|| {
                crate::pipeline::replay::replay_file(path, capture, &|_| {})
                    .map(|mut run| {
                        run.recording = name.to_string();
                        as_value_text(&run)
                    })
                    .map_err(|e| e.to_string())
            })
            .clone()?;
        if !recovered {
            return Ok(made);
        }
        let mut run: crate::report::RunReport =
            serde_json::from_str(&made).map_err(|e| e.to_string())?;
        run.mark_recovered();
        Ok(as_value_text(&run))
    }
}

/// Runs `stagecal verify --store DIR`.
pub fn run(
    dir: &Path,
    expect: Option<&str>,
    analysis: &super::certificate::AnalysisArgs,
) -> anyhow::Result<Outcome> {
    if let Some(h) = expect {
        if h.len() != 64 || !h.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f')) {
            return Err(Unusable::new(
                "--expect",
                format!("{h:?}: the newest hash an earlier `verify --store` printed, 64 lower-case hex digits"),
            )
            .into());
        }
    }
    let given = analysis.capture.given();
    if analysis.config.is_none() && !given.is_empty() {
        return Err(Unusable::new(
            given.join(", "),
            "the capture flags set how --store's runs are analysed again, which needs the daemon's --config (its recordings directory)",
        )
        .into());
    }
    let file = dir.join(crate::store::DB_FILE);
    if !file.is_file() || std::fs::metadata(&file).is_ok_and(|m| m.len() == 0) {
        return Err(Unusable::new(
            format!("{}", dir.display()),
            format!(
                "holds no results store ({} is not a file, or is empty): give the daemon's [daemon] data_dir",
                crate::store::DB_FILE
            ),
        )
        .into());
    }
    let mut daemon = match &analysis.config {
        Some(p) => {
            let recordings = crate::config::Config::load(p)?.daemon.recordings_dir;
            if !recordings.is_dir() {
                return Err(Unusable::new(
                    format!("{}", p.display()),
                    format!(
                        "its [daemon] recordings_dir {} is not a directory: give the configuration of the daemon whose store this is",
                        recordings.display()
                    ),
                )
                .into());
            }
            Some(Daemon {
                recordings,
                capture: analysis.capture.resolve(Some(p))?,
                again: HashMap::new(),
            })
        }
        None => None,
    };
    // Read as it is: a guard dropped by hand stays missing, and is named.
    // Looked for before the store is opened: a reader of a WAL database makes one.
    let wal = dir.join(format!("{}-wal", crate::store::DB_FILE));
    let had_wal = wal.exists();
    let (s, missing) = Store::open_to_check(dir).map_err(|e| {
        let mut why = crate::outcome::sentence(&e);
        // A database file that holds no schema at all, beside no WAL: most often a
        // copy of the file alone taken while a daemon ran, its rows left in the WAL.
        if matches!(e, crate::store::StoreError::Older { found: 0, .. }) && !had_wal {
            why = format!(
                "{why} (a schema version of 0 is a database with nothing in it: if it is a copy taken while the daemon ran, its rows are in the {} file it was not copied with; copy both, or stop the daemon first)",
                wal.display()
            );
        }
        Unusable::new(dir.display().to_string(), why)
    })?;
    crate::outcome::watch_signals();
    let mut said = Said::default();
    for name in missing {
        said.differs(format!("the store's guard {name} is missing (dropped outside stagecal): what it guards may have been changed without it; the lines below say what was"));
    }
    let read = |what: &str, e: crate::store::StoreError| {
        format!(
            "{what} cannot be read as this stagecal wrote it: {}",
            crate::outcome::sentence(&e)
        )
    };
    let log = s.audit().unwrap_or_else(|e| {
        said.differs(read("the audit log", e));
        Vec::new()
    });
    chain(&log, expect, &mut said);
    match s.stored_users() {
        Ok(stored) => users::users(&stored, &log, &mut said),
        Err(e) => said.differs(read("the users", e)),
    }
    let certificates = s.certificates().unwrap_or_else(|e| {
        said.differs(read("the certificates", e));
        Vec::new()
    });
    let revisions = s.all_run_revisions().unwrap_or_else(|e| {
        said.differs(read("the runs' revisions", e));
        Vec::new()
    });
    let issues: Vec<(&AuditEntry, audit::Issue)> = log
        .iter()
        .filter_map(|e| audit::issue_of(e).map(|i| (e, i)))
        .collect();
    for c in certificates.iter().filter(|c| c.signed.is_some()) {
        issued(c, &issues, &mut said);
        certified(c, &revisions, daemon.as_mut(), &mut said);
        crate::outcome::interrupted()?;
    }
    for (e, i) in &issues {
        let held = certificates
            .iter()
            .any(|c| c.number == i.number && c.signed.is_some());
        if !held {
            said.differs(format!("certificate {}: the audit log records its issue at entry {} (PDF {}), and the store holds no issued certificate of that number (deleted, or put back to draft)", i.number, e.seq, i.pdf_sha256));
        }
    }
    match s.list_runs(None, None) {
        Ok(list) => {
            for p in &list.problems {
                said.differs(format!("a stored run cannot be read: {p}"));
            }
            runs(&list.rows, &revisions, &log, daemon.as_mut(), &mut said)?;
        }
        Err(e) => said.differs(read("the stored runs", e)),
    }
    if daemon.is_none() {
        said.unchecked("the certified recordings' bytes, and the runs and revisions against their recordings: give the daemon's configuration with --config".to_string());
    }
    crate::outcome::interrupted()?;
    said_with(&dir.display().to_string(), &said.lines, &said.unchecked)
}

/// The chain, and the hash kept from before.
fn chain(log: &[AuditEntry], expect: Option<&str>, said: &mut Said) {
    let newest = log.last().map_or(audit::GENESIS, |e| e.hash.as_str());
    match crate::store::check_chain(log) {
        Ok(()) => said.holds(format!(
            "the audit log's {} entries chain, each holding the hash of the one before; the newest is {newest} (keep it, and give it as --expect next time)",
            log.len(),
        )),
        Err(b) => said.differs(format!("the audit log does not chain: {b}")),
    }
    match expect {
        Some(want) if log.iter().any(|e| e.hash == want) => {
            said.holds(format!("the log holds the entry of hash {want}, kept from before"));
        }
        Some(want) => said.differs(format!("the log holds no entry of hash {want}: entries from it on were cut, or the log was written again")),
        None => said.unchecked("that no entry was cut from the log's end, or the log written again whole (a chain shows neither alone): give --expect HASH, the newest hash of an earlier run kept outside the store".to_string()),
    }
}

/// An issued row against its PDF's hash and the log's record of its issue.
fn issued(c: &CertificateRow, issues: &[(&AuditEntry, audit::Issue)], said: &mut Said) {
    let got = certificate::hex(&sha2::Sha256::digest(&c.pdf));
    said.check(
        got == c.pdf_sha256,
        if got == c.pdf_sha256 {
            format!(
                "certificate {}: its PDF has the SHA-256 it states, {got}",
                c.number
            )
        } else {
            format!(
                "certificate {}: its PDF has SHA-256 {got}, its row states {} (edited)",
                c.number, c.pdf_sha256
            )
        },
    );
    let Some(sig) = c.signed.as_ref() else { return };
    let of: Vec<&(&AuditEntry, audit::Issue)> = issues
        .iter()
        .filter(|(_, i)| i.number == c.number)
        .collect();
    match of.as_slice() {
        [(e, i)] if i.pdf_sha256 == c.pdf_sha256 && i.signed_by == sig.by && i.signer_role == sig.role && e.at_ns == sig.at_ns => said.holds(
            format!("certificate {}: issued by {} as {}, as the audit log records at entry {}", c.number, sig.by, sig.role, e.seq),
        ),
        [(e, i)] => said.differs(format!(
            "certificate {}: the store says PDF {} signed by {} as {} at {} ns; the audit log, at entry {}, PDF {} signed by {} as {} at {} ns (edited)",
            c.number, c.pdf_sha256, sig.by, sig.role, sig.at_ns, e.seq, i.pdf_sha256, i.signed_by, i.signer_role, e.at_ns
        )),
        [] => said.differs(format!("certificate {}: the audit log has no record of its issue (issued outside the daemon, or its entry lost)", c.number)),
        many => said.differs(format!(
            "certificate {}: the audit log records {} issues of it (entries {}): an issued certificate is issued once",
            c.number,
            many.len(),
            many.iter().map(|(e, _)| e.seq.to_string()).collect::<Vec<_>>().join(", ")
        )),
    }
}

/// An issued certificate's facts against its row, the revisions it names against
/// the store, and (with the daemon's recordings) its recordings' bytes and those
/// revisions against the recordings analysed again with its capture settings.
fn certified(
    c: &CertificateRow,
    revisions: &[RunRevision],
    mut daemon: Option<&mut Daemon>,
    said: &mut Said,
) {
    let n = &c.number;
    let facts = verify::read_pdf(&c.pdf)
        .map_err(|e| e.to_string())
        .and_then(|s| {
            serde_json::from_slice::<certificate::Facts>(&s.facts_json).map_err(|e| e.to_string())
        });
    let facts = match facts {
        Ok(f) => f,
        Err(why) => {
            said.differs(format!(
                "certificate {n}: its PDF is not a certificate stagecal made: {why}"
            ));
            return;
        }
    };
    let sig = c.signed.as_ref();
    let row_recordings: Option<serde_json::Value> = serde_json::from_str(&c.recordings).ok();
    let pdf_recordings = serde_json::to_value(&facts.recordings).ok();
    let mismatches: Vec<String> = [
        (facts.number != *n).then(|| format!("number {:?}", facts.number)),
        (row_recordings != pdf_recordings).then(|| {
            format!(
                "recordings {}",
                serde_json::to_string(&facts.recordings).unwrap_or_default()
            )
        }),
        (facts.replaces != c.replaces).then(|| format!("replaces {:?}", facts.replaces)),
        (facts.authorised.as_ref().map(|a| (&a.name, &a.role)) != sig.map(|s| (&s.by, &s.role)))
            .then(|| {
                format!(
                    "authorised by {:?}",
                    facts
                        .authorised
                        .as_ref()
                        .map(|a| format!("{} as {}", a.name, a.role))
                )
            }),
    ]
    .into_iter()
    .flatten()
    .collect();
    if mismatches.is_empty() {
        said.holds(format!("certificate {n}: its row states the number, recordings, revisions, signer and replaced certificate its PDF does"));
    } else {
        said.differs(format!(
            "certificate {n}: its row does not state what its PDF does, which says {} (the row or the PDF edited)",
            mismatches.join("; ")
        ));
    }
    let capture = certificate::stated_capture(&facts);
    for r in &facts.recordings {
        let Some(k) = r.revision else {
            said.unchecked(format!(
                "certificate {n}: names no analysis revision of {} (made from files by `stagecal certificate`, or before the store kept revisions)",
                r.name
            ));
            continue;
        };
        let held = revisions
            .iter()
            .find(|v| v.recording == r.name && v.revision == k);
        match held {
            Some(_) => said.holds(format!("certificate {n}: rests on revision {k} of {}, which the store holds", r.name)),
            None => said.differs(format!("certificate {n}: rests on revision {k} of {}, which the store does not hold (deleted)", r.name)),
        }
        let Some(d) = daemon.as_deref_mut() else {
            continue;
        };
        let path = match d.path(&r.name) {
            Ok(p) => p,
            Err(why) => {
                said.unchecked(format!(
                    "certificate {n}: {why}: its bytes and revision {k} against it"
                ));
                continue;
            }
        };
        match crate::datadir::inputs::sha256_file(&path) {
            Ok((got, _)) if got == r.sha256 => said.holds(format!(
                "certificate {n}: {} has the SHA-256 it states, {got}",
                r.name
            )),
            Ok((got, _)) => {
                said.differs(format!(
                    "certificate {n}: {} has SHA-256 {got}; the certificate states {} (the recording changed after it was issued)",
                    r.name, r.sha256
                ));
                continue;
            }
            Err(e) => {
                said.differs(format!("certificate {n}: {} cannot be read: {e}", r.name));
                continue;
            }
        }
        let (Some(rev), Ok(capture)) = (held, capture.as_ref()) else {
            if let Err(e) = &capture {
                said.differs(format!(
                    "certificate {n}: its capture settings cannot be used: {e}"
                ));
            }
            continue;
        };
        let Some((stored, recovered)) = as_named(&rev.report_json, &r.name) else {
            said.differs(format!(
                "certificate {n}: revision {k} of {} is not a run report",
                r.name
            ));
            continue;
        };
        match d.analysed(&r.name, &path, capture, recovered) {
            Ok(json) if json == stored => said.holds(format!(
                "certificate {n}: {} analysed again with the certificate's capture settings gives revision {k}",
                r.name
            )),
            Ok(json) => said.differs(format!(
                "certificate {n}: {} analysed again with the certificate's capture settings does not give revision {k}: {}",
                r.name,
                json_difference(&stored, &json, "revision", "recording")
            )),
            Err(e) => said.differs(format!("certificate {n}: {} cannot be analysed again: {e}", r.name)),
        }
    }
}

/// Each recording's revisions numbered 1, 2, … without a gap, its stored run its
/// newest, and (with the daemon's recordings) the newest against its recording
/// analysed again with the capture settings it was made with.
fn runs(
    rows: &[crate::store::RunRow],
    revisions: &[RunRevision],
    log: &[AuditEntry],
    mut daemon: Option<&mut Daemon>,
    said: &mut Said,
) -> anyhow::Result<()> {
    let mut of: BTreeMap<&str, Vec<&RunRevision>> = BTreeMap::new();
    for r in revisions {
        of.entry(r.recording.as_str()).or_default().push(r);
    }
    recorded(&of, log, said);
    for (name, revs) in &of {
        if let Some((i, r)) = revs
            .iter()
            .enumerate()
            .find(|(i, r)| r.revision != *i as u64 + 1)
        {
            said.differs(format!(
                "{name}: its analysis revisions skip {} (the next held is {}: deleted)",
                i + 1,
                r.revision
            ));
        }
        // As JSON values: the same report written with other spacing or key order is
        // the same report.
        let same = |a: &str, b: &str| match (
            serde_json::from_str::<serde_json::Value>(a),
            serde_json::from_str::<serde_json::Value>(b),
        ) {
            (Ok(x), Ok(y)) => x == y,
            _ => a == b,
        };
        if let Some(w) = revs
            .windows(2)
            .find(|w| same(&w[0].report_json, &w[1].report_json))
        {
            said.differs(format!(
                "{name}: its revision {} repeats revision {}'s report (an analysis that gives the same report is the same revision: one was written by hand)",
                w[1].revision, w[0].revision
            ));
        }
        if !rows.iter().any(|row| row.recording == *name) {
            said.differs(format!(
                "{name}: has {} analysis revision{} and no stored run (deleted)",
                revs.len(),
                if revs.len() == 1 { "" } else { "s" }
            ));
        }
    }
    for row in rows {
        crate::outcome::interrupted()?;
        let name = row.recording.as_str();
        let Some(newest) = of.get(name).and_then(|v| v.last()) else {
            said.differs(format!(
                "{name}: a stored run with no analysis revision (its revisions deleted)"
            ));
            continue;
        };
        let k = newest.revision;
        if row.report_json == newest.report_json {
            said.holds(format!(
                "{name}: the stored run is its newest analysis revision, {k}"
            ));
            columns(row, said);
        } else {
            said.differs(format!(
                "{name}: the stored run is not its newest analysis revision {k}: {}",
                json_difference(&newest.report_json, &row.report_json, "revision", "run")
            ));
            continue;
        }
        let Some(d) = daemon.as_deref_mut() else {
            continue;
        };
        let path = match d.path(name) {
            Ok(p) => p,
            Err(why) => {
                said.unchecked(format!("{why}: its revision {k} against it"));
                continue;
            }
        };
        // The size the run was analysed at (the modification time is not held to:
        // a copy of the recordings without `cp -p` changes it).
        match std::fs::metadata(&path).map(|m| m.len()) {
            Ok(len) if len != row.file_size => said.differs(format!(
                "{name}: its stored run was analysed from a recording of {} bytes; the recording is {len} bytes",
                row.file_size
            )),
            _ => {}
        }
        let Some((stored, recovered)) = as_named(&newest.report_json, name) else {
            said.differs(format!("{name}: revision {k} is not a run report"));
            continue;
        };
        let (capture, whose) = match newest.capture() {
            Some(Ok(c)) => (c, "the capture settings it was made with"),
            Some(Err(e)) => {
                said.differs(format!(
                    "{name}: revision {k}'s capture settings cannot be used: {e}"
                ));
                continue;
            }
            None => (
                d.capture.clone(),
                "--config's capture settings: the revision was made before revisions kept theirs",
            ),
        };
        let this = crate::store::revisions::software();
        let revs = of.get(name).map(Vec::as_slice).unwrap_or_default();
        match d.analysed(name, &path, &capture, recovered) {
            Ok(json) if json == stored => said.holds(format!(
                "{name}: analysed again from the recording (with {whose}), it gives revision {k}"
            )),
            Ok(json) => {
                let at = json_difference(&stored, &json, "revision", "recording");
                match another_version(newest, revs) {
                    // Another version's analysis may differ by design: not a changed
                    // record, and not one this version can check.
                    Some(Ok(why)) => said.unchecked(format!(
                        "{name}: revision {k}: {why}, and {this} analyses the recording otherwise ({at}): check it with that version"
                    )),
                    Some(Err(why)) => said.differs(format!(
                        "{name}: analysed again from the recording (with {whose}), it does not give revision {k} ({at}), and {why}"
                    )),
                    None => said.differs(format!(
                        "{name}: analysed again from the recording (with {whose}), it does not give revision {k}: {at}"
                    )),
                }
            }
            Err(e) => said.differs(format!("{name}: cannot be analysed again: {e}")),
        }
    }
    Ok(())
}

/// Each recording's revisions against the audit log's records of them, both ways: a
/// revision edited, deleted, renumbered or retimed past the triggers no longer has its
/// record.
fn recorded(of: &BTreeMap<&str, Vec<&RunRevision>>, log: &[AuditEntry], said: &mut Said) {
    let records: Vec<(u64, crate::store::Recorded)> = log
        .iter()
        .filter_map(|e| crate::store::Recorded::in_entry(e).map(|r| (e.seq, r)))
        .collect();
    for (name, revs) in of {
        let mut wrong = Vec::new();
        for r in revs {
            let want = crate::store::Recorded::of(r);
            let found: Vec<&(u64, crate::store::Recorded)> = records
                .iter()
                .filter(|(_, x)| x.recording == want.recording && x.revision == want.revision)
                .collect();
            match found.as_slice() {
                [(_, x)] if *x == want => {}
                [(seq, x)] => wrong.push(format!(
                    "revision {} is not what entry {seq} records: the store's has {}",
                    r.revision,
                    want.differences(x)
                )),
                [] => wrong.push(format!(
                    "revision {} has no record in the audit log",
                    r.revision
                )),
                many => wrong.push(format!(
                    "revision {} is recorded {} times",
                    r.revision,
                    many.len()
                )),
            }
        }
        if wrong.is_empty() {
            said.holds(format!(
                "{name}: {} as the audit log records {}",
                if revs.len() == 1 {
                    "its analysis revision is".to_string()
                } else {
                    format!("its {} analysis revisions are", revs.len())
                },
                if revs.len() == 1 { "it" } else { "them" }
            ));
        } else {
            said.differs(format!(
                "{name}: {} (edited, renumbered or made outside stagecal)",
                wrong.join("; ")
            ));
        }
    }
    for (seq, x) in &records {
        let held = of
            .get(x.recording.as_str())
            .is_some_and(|v| v.iter().any(|r| r.revision == x.revision));
        if !held {
            said.differs(format!(
                "{}: the audit log records its revision {} at entry {seq}, which the store does not hold (deleted or renumbered)",
                x.recording, x.revision
            ));
        }
    }
}
