//! Every analysis of a recording, kept: `runs` holds a recording's latest run, and
//! each analysis that gives another report than the one before is the recording's next
//! revision here (numbered 1, 2, … per recording), never an overwrite. An analysis that
//! gives the same report is the same revision. Triggers refuse changing or deleting a
//! revision ([`super::migrations::GUARDS`]), and each revision is recorded in the audit
//! log in the transaction that writes it (its recording, number, time, report's
//! SHA-256, and the capture settings and stagecal version that made it: [`recorded`]),
//! so that a revision edited, deleted or renumbered past the triggers breaks its
//! record; `stagecal verify --store` holds the revisions to their records, the runs to
//! their newest revisions and the revisions to their recordings, each analysed again
//! with the capture settings it was made with (a `[capture]` changed since then is not
//! a revision that differs).

use super::{sql, Store, StoreError};
use rusqlite::OptionalExtension;

/// One analysis of a recording as stored.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunRevision {
    /// The recording's file name.
    pub recording: String,
    /// Its number, from 1 per recording.
    pub revision: u64,
    /// When the analysis ran, ns since the Unix epoch.
    pub analyzed_ns: u64,
    /// The run report as JSON, as stored.
    pub report_json: String,
    /// The capture settings the analysis ran with, as JSON (`None`: a revision made
    /// before migration 7, which kept none).
    pub capture_json: Option<String>,
    /// The software that made it, `stagecal VERSION` (`None`: likewise).
    pub software: Option<String>,
}

/// The software a revision made by this code names ([`RunRevision::software`]).
pub fn software() -> String {
    format!("stagecal {}", env!("CARGO_PKG_VERSION"))
}

/// The first stagecal whose revisions name their software (migration 7): a revision
/// naming an older one was not made by what it names.
pub const FIRST_NAMING_SOFTWARE: (u64, u64, u64) = (0, 1, 0);

/// The version `software` names, when it is `stagecal MAJOR.MINOR.PATCH` (a pre-release
/// or build suffix after `-` or `+` allowed, of letters, digits, `.` and `-`) as
/// [`software`] writes it: each number without a leading zero, as Cargo writes
/// versions; `None` for any other text.
pub fn version_of(software: &str) -> Option<(u64, u64, u64)> {
    let v = software.strip_prefix("stagecal ")?;
    if v.len() > 64 {
        return None;
    }
    let core = v.split(['-', '+']).next()?;
    let suffix = &v[core.len()..];
    if suffix.len() == 1
        || !suffix
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"+-.".contains(&b))
    {
        return None;
    }
    let mut parts = core.split('.');
    let mut next = || -> Option<u64> {
        let p = parts.next()?;
        if p.is_empty()
            || p.len() > 9
            || (p.len() > 1 && p.starts_with('0'))
            || !p.bytes().all(|b| b.is_ascii_digit())
        {
            return None;
        }
        p.parse().ok()
    };
    let found = (next()?, next()?, next()?);
    parts.next().is_none().then_some(found)
}

/// Why a revision's capture settings cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// Not capture settings at all.
    #[error("{}: not capture settings: {source}", shorten(.stored))]
    Unreadable {
        /// The stored text.
        stored: String,
        /// Why.
        source: serde_json::Error,
    },
    /// A setting out of its range.
    #[error(transparent)]
    OutOfRange(#[from] crate::align::CaptureConfigError),
    /// Settings read, but not all of them, by name, as stagecal writes them.
    #[error("{} are not the capture settings as stagecal writes them ({written})", shorten(.stored))]
    NotAsWritten {
        /// The stored text.
        stored: String,
        /// The same settings as stagecal writes them.
        written: String,
    },
}

impl RunRevision {
    /// The capture settings the revision was made with (`None`: it kept none), or why
    /// they cannot be used: not all of them, by name, as this code writes them (an
    /// array, a missing or unknown key, another spelling of a number), or out of range.
    pub fn capture(&self) -> Option<Result<crate::align::CaptureConfig, CaptureError>> {
        let json = self.capture_json.as_deref()?;
        Some((|| {
            let c: crate::align::CaptureConfig =
                serde_json::from_str(json).map_err(|source| CaptureError::Unreadable {
                    stored: json.to_string(),
                    source,
                })?;
            c.validate()?;
            // A capture config is plain numbers: serialising cannot fail.
            let written = serde_json::to_string(&c).unwrap_or_default();
            if canonical(&written) != canonical(json) {
                return Err(CaptureError::NotAsWritten {
                    stored: json.to_string(),
                    written,
                });
            }
            Ok(c)
        })())
    }
}

/// `text` for a line of output: at most 80 characters, the cut said.
pub fn shorten(text: &str) -> String {
    match text.char_indices().nth(80) {
        Some((i, _)) => format!("{}… ({} bytes)", &text[..i], text.len()),
        None => text.to_string(),
    }
}

/// `json` as one text whatever its spacing and key order (the audit log keeps the
/// capture settings as an object); a text that is no JSON stays as it is, and so
/// differs from any record of it.
fn canonical(json: &str) -> String {
    serde_json::from_str::<serde_json::Value>(json)
        .map_or_else(|_| json.to_string(), |v| v.to_string())
}

/// The audit log's record of a revision (its outcome).
pub fn recorded(r: &Recorded) -> String {
    let mut v = serde_json::json!({
        "run": r.recording,
        "revision": r.revision,
        "analyzed_ns": r.analyzed_ns,
        "report_sha256": r.report_sha256,
    });
    if let Some(c) = &r.capture {
        v["capture"] = serde_json::from_str(c).unwrap_or_else(|_| c.clone().into());
    }
    if let Some(s) = &r.software {
        v["software"] = s.clone().into();
    }
    v.to_string()
}

/// A revision as the audit log records it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recorded {
    /// The recording's file name.
    pub recording: String,
    /// The revision's number.
    pub revision: u64,
    /// When its analysis ran, ns since the Unix epoch.
    pub analyzed_ns: u64,
    /// The SHA-256 of its report JSON, hex.
    pub report_sha256: String,
    /// Its capture settings, [`canonical`] JSON (`None`: not recorded).
    pub capture: Option<String>,
    /// The software that made it (`None`: not recorded).
    pub software: Option<String>,
}

impl Recorded {
    /// The record of `r`.
    pub fn of(r: &RunRevision) -> Recorded {
        use sha2::Digest;
        Recorded {
            recording: r.recording.clone(),
            revision: r.revision,
            analyzed_ns: r.analyzed_ns,
            report_sha256: crate::datadir::inputs::hex(&sha2::Sha256::digest(
                r.report_json.as_bytes(),
            )),
            capture: r.capture_json.as_deref().map(canonical),
            software: r.software.clone(),
        }
    }

    /// What of `self` differs from `recorded`, as `analysed at … (recorded: …)`
    /// clauses joined by `; ` (empty when nothing does).
    pub fn differences(&self, recorded: &Recorded) -> String {
        let shown = |o: &Option<String>| o.clone().unwrap_or_else(|| "none".into());
        let mut out = Vec::new();
        if self.analyzed_ns != recorded.analyzed_ns {
            out.push(format!(
                "analysed at {} ns (recorded: {} ns)",
                self.analyzed_ns, recorded.analyzed_ns
            ));
        }
        if self.report_sha256 != recorded.report_sha256 {
            out.push(format!(
                "report SHA-256 {} (recorded: {})",
                self.report_sha256, recorded.report_sha256
            ));
        }
        if self.capture != recorded.capture {
            out.push(format!(
                "capture settings {} (recorded: {})",
                shown(&self.capture),
                shown(&recorded.capture)
            ));
        }
        if self.software != recorded.software {
            out.push(format!(
                "software {} (recorded: {})",
                shown(&self.software),
                shown(&recorded.software)
            ));
        }
        out.join("; ")
    }

    /// The revision an audit entry records, if it records one.
    pub fn in_entry(e: &super::AuditEntry) -> Option<Recorded> {
        if e.action != ACTION {
            return None;
        }
        let v: serde_json::Value = serde_json::from_str(&e.outcome).ok()?;
        Some(Recorded {
            recording: v.get("run")?.as_str()?.to_string(),
            revision: v.get("revision")?.as_u64()?,
            analyzed_ns: v.get("analyzed_ns")?.as_u64()?,
            report_sha256: v.get("report_sha256")?.as_str()?.to_string(),
            capture: v.get("capture").map(|c| match c {
                serde_json::Value::String(s) => s.clone(),
                other => other.to_string(),
            }),
            software: v
                .get("software")
                .and_then(|s| s.as_str())
                .map(str::to_string),
        })
    }
}

/// The audit log's `action` of a revision recorded (its `who` is `stagecal`: an
/// analysis, not a request).
pub const ACTION: &str = "analysis revision";

fn log_in(tx: &rusqlite::Transaction<'_>, r: &RunRevision) -> Result<(), StoreError> {
    super::audit::append_in(
        tx,
        r.analyzed_ns,
        "stagecal",
        ACTION,
        &recorded(&Recorded::of(r)),
    )?;
    Ok(())
}

/// Records in the audit log, once per store, the revisions a store older than them
/// got from its runs at migration 6 (a write transaction of its own, marked in
/// `settings` so that two processes opening the store do not both record them).
pub(super) fn record_migrated(conn: &mut rusqlite::Connection) -> Result<(), StoreError> {
    super::once(
        conn,
        "revisions_recorded",
        "record the migrated revisions",
        |tx| {
            let revisions: Vec<RunRevision> = {
                let mut stmt = tx
                    .prepare(
                        "SELECT recording, revision, analyzed_ns, report_json, capture_json, software
                         FROM run_revisions ORDER BY analyzed_ns, recording, revision",
                    )
                    .map_err(sql("read run revisions"))?;
                let rows = stmt
                    .query_map([], decode)
                    .map_err(sql("read run revisions"))?;
                rows.collect::<Result<_, _>>()
                    .map_err(sql("read run revisions"))?
            };
            for r in &revisions {
                log_in(tx, r)?;
            }
            Ok(())
        },
    )
}

/// Records `report_json`, made with the capture settings `capture_json` by this code,
/// as the newest revision of `recording` inside `tx` (a write transaction), and in the
/// audit log, unless it is the newest already; returns the revision it is.
pub(super) fn record_in(
    tx: &rusqlite::Transaction<'_>,
    recording: &str,
    analyzed_ns: i64,
    report_json: &str,
    capture_json: &str,
) -> Result<u64, StoreError> {
    let newest: Option<(i64, String)> = tx
        .query_row(
            "SELECT revision, report_json FROM run_revisions WHERE recording = ?1
             ORDER BY revision DESC LIMIT 1",
            [recording],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .optional()
        .map_err(sql("read a run's revisions"))?;
    let next = match newest {
        Some((n, json)) if json == report_json => return Ok(u64::try_from(n).unwrap_or(0)),
        Some((n, _)) => n.saturating_add(1),
        None => 1,
    };
    let software = software();
    tx.execute(
        "INSERT INTO run_revisions (recording, revision, analyzed_ns, report_json, capture_json, software)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
        rusqlite::params![recording, next, analyzed_ns, report_json, capture_json, software],
    )
    .map_err(sql("record a run revision"))?;
    let revision = u64::try_from(next).unwrap_or(0);
    log_in(
        tx,
        &RunRevision {
            recording: recording.to_string(),
            revision,
            analyzed_ns: u64::try_from(analyzed_ns).unwrap_or(0),
            report_json: report_json.to_string(),
            capture_json: Some(capture_json.to_string()),
            software: Some(software),
        },
    )?;
    Ok(revision)
}

fn decode(r: &rusqlite::Row<'_>) -> rusqlite::Result<RunRevision> {
    Ok(RunRevision {
        recording: r.get(0)?,
        revision: u64::try_from(r.get::<_, i64>(1)?).unwrap_or(0),
        analyzed_ns: u64::try_from(r.get::<_, i64>(2)?).unwrap_or(0),
        report_json: r.get(3)?,
        capture_json: r.get(4)?,
        software: r.get(5)?,
    })
}

impl Store {
    /// The revisions of `recording`, oldest first (none when it was never analysed).
    pub fn run_revisions(&self, recording: &str) -> Result<Vec<RunRevision>, StoreError> {
        self.revisions_where("WHERE recording = ?1", [recording])
    }

    /// Every revision of every recording, by recording and then revision.
    pub fn all_run_revisions(&self) -> Result<Vec<RunRevision>, StoreError> {
        self.revisions_where("", [])
    }

    fn revisions_where<P: rusqlite::Params>(
        &self,
        filter: &str,
        params: P,
    ) -> Result<Vec<RunRevision>, StoreError> {
        let conn = self.read();
        let mut stmt = conn
            .prepare(&format!(
                "SELECT recording, revision, analyzed_ns, report_json, capture_json, software
                 FROM run_revisions {filter} ORDER BY recording, revision"
            ))
            .map_err(sql("read run revisions"))?;
        let rows = stmt
            .query_map(params, decode)
            .map_err(sql("read run revisions"))?;
        rows.collect::<Result<_, _>>()
            .map_err(sql("read run revisions"))
    }
}

#[cfg(test)]
mod tests {
    use crate::store::{RunRow, Store};

    fn row(name: &str, analyzed_ns: u64, json: &str) -> RunRow {
        RunRow {
            recording: name.into(),
            session_id: None,
            axis: "x".into(),
            started_ns: 1,
            file_size: 10,
            file_mtime_ns: 2,
            analyzed_ns,
            report_json: json.into(),
            ratio: Some(0.31),
            ratio_ci_lo: None,
            ratio_ci_hi: None,
            stroke_input_um: None,
            stroke_output_um: None,
            sd_x_um: None,
            sd_y_um: None,
            sd_z_um: None,
            natural_frequency_hz: None,
            warnings: 0,
        }
    }

    #[test]
    fn another_report_is_a_new_revision_and_the_same_one_is_not() {
        let s = Store::open_in_memory().unwrap();
        assert_eq!(
            s.put_run(
                &row("a.mcap", 10, "{\"r\":1}"),
                &crate::align::CaptureConfig::default()
            )
            .unwrap(),
            1
        );
        // The same report analysed again later: the same revision.
        assert_eq!(
            s.put_run(
                &row("a.mcap", 20, "{\"r\":1}"),
                &crate::align::CaptureConfig::default()
            )
            .unwrap(),
            1
        );
        assert_eq!(
            s.put_run(
                &row("a.mcap", 30, "{\"r\":2}"),
                &crate::align::CaptureConfig::default()
            )
            .unwrap(),
            2
        );
        assert_eq!(
            s.put_run(
                &row("b.mcap", 40, "{\"r\":9}"),
                &crate::align::CaptureConfig::default()
            )
            .unwrap(),
            1
        );
        // Back to the first report: a third revision, not the first again.
        assert_eq!(
            s.put_run(
                &row("a.mcap", 50, "{\"r\":1}"),
                &crate::align::CaptureConfig::default()
            )
            .unwrap(),
            3
        );
        let revs = s.run_revisions("a.mcap").unwrap();
        let seen: Vec<(u64, u64, &str)> = revs
            .iter()
            .map(|r| (r.revision, r.analyzed_ns, r.report_json.as_str()))
            .collect();
        assert_eq!(
            seen,
            [
                (1, 10, "{\"r\":1}"),
                (2, 30, "{\"r\":2}"),
                (3, 50, "{\"r\":1}")
            ]
        );
        assert_eq!(
            s.get_run("a.mcap").unwrap().unwrap().report_json,
            "{\"r\":1}"
        );
        assert_eq!(s.all_run_revisions().unwrap().len(), 4);
        assert!(s.run_revisions("c.mcap").unwrap().is_empty());
    }

    #[test]
    fn a_revision_keeps_its_capture_settings_and_software_and_its_record_says_them() {
        let s = Store::open_in_memory().unwrap();
        let capture = crate::align::CaptureConfig {
            window_s: 0.25,
            ..Default::default()
        };
        s.put_run(&row("a.mcap", 10, "{\"r\":1}"), &capture)
            .unwrap();
        // The same report with other settings is the same revision, as it was made.
        let other = crate::align::CaptureConfig::default();
        s.put_run(&row("a.mcap", 20, "{\"r\":1}"), &other).unwrap();
        let revs = s.run_revisions("a.mcap").unwrap();
        assert_eq!(revs.len(), 1);
        let kept: crate::align::CaptureConfig =
            serde_json::from_str(revs[0].capture_json.as_deref().unwrap()).unwrap();
        assert_eq!(kept, capture);
        assert_eq!(
            revs[0].software.as_deref(),
            Some(super::software().as_str())
        );
        assert!(super::software().starts_with("stagecal "));
        // The audit log's record of it reads back as the revision's own.
        let log = s.audit().unwrap();
        let found: Vec<super::Recorded> =
            log.iter().filter_map(super::Recorded::in_entry).collect();
        assert_eq!(found, [super::Recorded::of(&revs[0])]);
        let outcome: serde_json::Value = serde_json::from_str(&log[0].outcome).unwrap();
        assert_eq!(outcome["capture"]["window_s"], 0.25);
        assert_eq!(outcome["software"], super::software());
    }

    #[test]
    fn a_version_is_read_only_as_stagecal_writes_it() {
        assert!(super::version_of(&super::software()).is_some());
        assert_eq!(super::version_of("stagecal 0.1.0"), Some((0, 1, 0)));
        assert_eq!(
            super::version_of("stagecal 12.3.45-rc.1"),
            Some((12, 3, 45))
        );
        assert_eq!(super::version_of("stagecal 1.2.3+abc"), Some((1, 2, 3)));
        for bad in [
            "stagecal",
            "stagecal 1.2",
            "stagecal 1.2.3.4",
            "stagecal 1..3",
            "stagecal v1.2.3",
            "stagecal 1.2.x",
            "stagecal  1.2.3",
            "Stagecal 1.2.3",
            "totally not a version",
            "stagecal 9999999999.0.0",
            "stagecal 0.1.00",
            "stagecal 01.1.0",
            "stagecal 1.2.3-",
            "stagecal 1.2.3+",
            "stagecal 1.2.3 ",
            "stagecal 1.2.3-a b",
            "stagecal 1.2.3+\u{202e}",
        ] {
            assert_eq!(super::version_of(bad), None, "{bad}");
        }
        let long = format!("stagecal 1.2.3-{}", "a".repeat(100));
        assert_eq!(super::version_of(&long), None);
        assert!(super::version_of(&super::software()).unwrap() >= super::FIRST_NAMING_SOFTWARE);
    }

    #[test]
    fn capture_settings_are_taken_only_whole_and_as_written() {
        let rev = |json: &str| super::RunRevision {
            recording: "a.mcap".into(),
            revision: 1,
            analyzed_ns: 1,
            report_json: "{}".into(),
            capture_json: Some(json.into()),
            software: None,
        };
        let written = serde_json::to_string(&crate::align::CaptureConfig::default()).unwrap();
        assert_eq!(
            rev(&written).capture().unwrap().unwrap(),
            crate::align::CaptureConfig::default()
        );
        // Key order and spacing are no difference.
        let v: serde_json::Value = serde_json::from_str(&written).unwrap();
        assert!(rev(&serde_json::to_string_pretty(&v).unwrap())
            .capture()
            .unwrap()
            .is_ok());
        for bad in [
            "[]".to_string(),
            "[0.01,0.05,8.0,0.15,0.3,0.1,0.02,10.0,0.4]".to_string(),
            "{\"window_s\":0.3}".to_string(),
            written.replace("}", ",\"extra\":1}"),
            written.replace("\"window_s\":0.3", "\"window_s\":-1.0"),
            "not json".to_string(),
            "null".to_string(),
        ] {
            assert!(rev(&bad).capture().unwrap().is_err(), "{bad}");
        }
        let none = super::RunRevision {
            capture_json: None,
            ..rev("")
        };
        assert!(none.capture().is_none());
        assert_eq!(super::shorten("short"), "short");
        let cut = super::shorten(&"x".repeat(200));
        assert!(
            cut.starts_with(&"x".repeat(80)) && cut.ends_with("… (200 bytes)"),
            "{cut}"
        );
    }

    #[test]
    fn differences_name_each_field_that_differs_and_only_those() {
        let a = super::Recorded {
            recording: "a.mcap".into(),
            revision: 1,
            analyzed_ns: 10,
            report_sha256: "aa".into(),
            capture: Some("{\"w\":1}".into()),
            software: Some("stagecal 1".into()),
        };
        assert_eq!(a.differences(&a.clone()), "");
        let b = super::Recorded {
            analyzed_ns: 11,
            capture: None,
            software: Some("stagecal 2".into()),
            ..a.clone()
        };
        assert_eq!(
            a.differences(&b),
            "analysed at 10 ns (recorded: 11 ns); capture settings {\"w\":1} (recorded: none); \
             software stagecal 1 (recorded: stagecal 2)"
        );
        // Spacing and key order are not a difference.
        assert_eq!(
            super::canonical("{ \"b\": 1, \"a\": 2 }"),
            super::canonical("{\"a\":2,\"b\":1}")
        );
        assert_eq!(super::canonical("not json"), "not json");
    }

    #[test]
    fn a_revision_is_never_changed_deleted_or_replaced() {
        let s = Store::open_in_memory().unwrap();
        s.put_run(
            &row("a.mcap", 10, "{}"),
            &crate::align::CaptureConfig::default(),
        )
        .unwrap();
        let c = s.conn();
        for (sql, why) in [
            (
                "UPDATE run_revisions SET report_json = '{\"x\":1}'",
                "never changes",
            ),
            ("DELETE FROM run_revisions", "never deleted"),
            (
                "INSERT OR REPLACE INTO run_revisions VALUES ('a.mcap', 1, 0, '{}', NULL, NULL)",
                "never replaced",
            ),
        ] {
            let e = c.execute_batch(sql).unwrap_err().to_string();
            assert!(e.contains(why), "{sql}: {e}");
        }
    }
}
