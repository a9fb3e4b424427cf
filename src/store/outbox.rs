//! The outbox: the rows a central store has yet to receive, in the order they were
//! written, in the station's own database (so it survives a restart and `kill -9` as
//! the rows themselves do).
//!
//! An entry names a row (a session by id, a run by recording), not a copy of it: the
//! forwarder sends the row as it is when it sends, with its revision, and the central
//! store keeps the newer of two copies. So a row written five times while the network
//! was down goes once it is back, an entry sent twice (a crash between the central
//! commit and the local delete) changes nothing, and nothing queued is lost.

use super::rows::{decode_run, decode_session, RUN_COLUMNS, SESSION_COLUMNS};
use super::{sql, RunRow, SessionRow, Store, StoreError};
use rusqlite::{params, OptionalExtension, Transaction};

/// What an outbox entry names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum OutboxKind {
    /// A session, by id.
    Session,
    /// An analyzed recording, by file name.
    Run,
}

impl OutboxKind {
    fn as_str(self) -> &'static str {
        match self {
            OutboxKind::Session => "session",
            OutboxKind::Run => "run",
        }
    }
}

/// One row waiting for the central store.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutboxEntry {
    /// Its place in the order of writes.
    pub seq: i64,
    /// What it names.
    pub kind: OutboxKind,
    /// The session id or the recording.
    pub key: String,
    /// When the write was made (the row's own time), ns since the Unix epoch.
    pub enqueued_ns: u64,
}

/// How much waits in the outbox.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Backlog {
    /// Entries waiting.
    pub depth: u64,
    /// The oldest entry's write time, ns since the Unix epoch (`None`: empty).
    pub oldest_ns: Option<u64>,
}

/// A session as the central store receives it.
#[derive(Debug, Clone, PartialEq)]
pub struct ForwardedSession {
    /// The row.
    pub row: SessionRow,
    /// Its number of updates (the central store keeps the highest).
    pub revision: i64,
}

/// The station and whether the store forwards, as last set ([`set_settings`]).
pub(super) fn settings(
    conn: &rusqlite::Connection,
) -> Result<(Option<super::StationId>, bool), StoreError> {
    let get = |key: &str| -> Result<Option<String>, StoreError> {
        conn.query_row("SELECT value FROM settings WHERE key = ?1", [key], |r| {
            r.get(0)
        })
        .optional()
        .map_err(sql("read the settings"))
    };
    let station = match get("station")? {
        Some(s) => Some(super::StationId::new(&s).map_err(|e| StoreError::Corrupt {
            what: format!("settings: {e}"),
        })?),
        None => None,
    };
    Ok((station, get("forward")?.as_deref() == Some("1")))
}

/// 128 random bits in hex: the process's randomly keyed hasher (std seeds it from the
/// operating system), twice.
fn new_instance() -> String {
    use std::hash::{BuildHasher, Hasher};
    let word = |salt: u64| {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u64(salt);
        h.finish()
    };
    format!("{:016x}{:016x}", word(1), word(2))
}

/// This data directory's instance mark (`None` before a daemon opened it for a station).
pub(super) fn instance(conn: &rusqlite::Connection) -> Result<Option<String>, StoreError> {
    conn.query_row(
        "SELECT value FROM settings WHERE key = 'instance'",
        [],
        |r| r.get(0),
    )
    .optional()
    .map_err(sql("read the settings"))
}

/// Keeps `station` and `forward`; the first time the store forwards, queues every
/// session and run it holds, oldest first, in the same transaction.
pub(super) fn set_settings(
    conn: &mut rusqlite::Connection,
    station: &super::StationId,
    forward: bool,
) -> Result<(), StoreError> {
    let tx = conn.transaction().map_err(sql("write the settings"))?;
    let was: Option<String> = tx
        .query_row(
            "SELECT value FROM settings WHERE key = 'forward'",
            [],
            |r| r.get(0),
        )
        .optional()
        .map_err(sql("read the settings"))?;
    if forward && was.as_deref() != Some("1") {
        tx.execute_batch(
            "INSERT INTO outbox (kind, key, enqueued_ns)
                 SELECT 'session', id, updated_ns FROM sessions ORDER BY created_ns, rowid;
             INSERT INTO outbox (kind, key, enqueued_ns)
                 SELECT 'run', recording, analyzed_ns FROM runs ORDER BY analyzed_ns, rowid;",
        )
        .map_err(sql("queue the history for the central store"))?;
    }
    // This data directory's own mark, made once: the central store lets one data
    // directory forward under a station id (`Central::claim`).
    tx.execute(
        "INSERT INTO settings (key, value) VALUES ('instance', ?1) ON CONFLICT (key) DO NOTHING",
        [new_instance()],
    )
    .map_err(sql("write the settings"))?;
    for (k, v) in [
        ("station", station.as_str()),
        ("forward", if forward { "1" } else { "0" }),
    ] {
        tx.execute(
            "INSERT INTO settings (key, value) VALUES (?1, ?2)
             ON CONFLICT (key) DO UPDATE SET value = excluded.value",
            params![k, v],
        )
        .map_err(sql("write the settings"))?;
    }
    tx.commit().map_err(sql("write the settings"))
}

impl Store {
    /// The station column's value for this store's writes.
    pub(super) fn station_name(&self) -> Option<&str> {
        self.station.as_ref().map(|s| s.as_str())
    }

    /// This data directory's instance mark, made the first time a daemon opened it for
    /// a station: the central store lets one data directory forward under a station id.
    pub fn instance(&self) -> Result<Option<String>, StoreError> {
        instance(&self.conn())
    }

    /// The station the store was opened for.
    pub fn station(&self) -> Option<&super::StationId> {
        self.station.as_ref()
    }

    /// Queues `key` for the central store inside the write's own transaction (nothing
    /// when the store does not forward).
    pub(super) fn queue(
        &self,
        tx: &Transaction<'_>,
        kind: OutboxKind,
        key: &str,
        at_ns: i64,
    ) -> Result<(), StoreError> {
        if !self.forward {
            return Ok(());
        }
        tx.execute(
            "INSERT INTO outbox (kind, key, enqueued_ns) VALUES (?1, ?2, ?3)",
            params![kind.as_str(), key, at_ns],
        )
        .map_err(sql("queue for the central store"))?;
        Ok(())
    }

    /// The oldest `limit` entries, in order. An entry of an unknown kind (written by a
    /// newer stagecal) is an error, not skipped: skipping it would lose it.
    pub fn outbox(&self, limit: usize) -> Result<Vec<OutboxEntry>, StoreError> {
        let conn = self.conn();
        let mut stmt = conn
            .prepare("SELECT seq, kind, key, enqueued_ns FROM outbox ORDER BY seq LIMIT ?1")
            .map_err(sql("read the outbox"))?;
        let limit = i64::try_from(limit).unwrap_or(i64::MAX);
        let rows = stmt
            .query_map([limit], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, i64>(3)?,
                ))
            })
            .map_err(sql("read the outbox"))?;
        let mut out = Vec::new();
        for row in rows {
            let (seq, kind, key, at) = row.map_err(sql("read the outbox"))?;
            let kind = match kind.as_str() {
                "session" => OutboxKind::Session,
                "run" => OutboxKind::Run,
                other => {
                    return Err(StoreError::Corrupt {
                        what: format!("outbox entry {seq} has kind {other:?}"),
                    })
                }
            };
            out.push(OutboxEntry {
                seq,
                kind,
                key,
                enqueued_ns: u64::try_from(at).unwrap_or(0),
            });
        }
        Ok(out)
    }

    /// Removes the entries up to and including `seq` (the central store has them).
    pub fn outbox_done(&self, seq: i64) -> Result<(), StoreError> {
        self.conn()
            .execute("DELETE FROM outbox WHERE seq <= ?1", [seq])
            .map_err(sql("clear the outbox"))?;
        Ok(())
    }

    /// How many entries wait, and since when.
    pub fn backlog(&self) -> Result<Backlog, StoreError> {
        let (depth, oldest): (i64, Option<i64>) = self
            .read()
            .query_row("SELECT count(*), min(enqueued_ns) FROM outbox", [], |r| {
                Ok((r.get(0)?, r.get(1)?))
            })
            .map_err(sql("read the outbox"))?;
        Ok(Backlog {
            depth: u64::try_from(depth).unwrap_or(0),
            oldest_ns: oldest.and_then(|o| u64::try_from(o).ok()),
        })
    }

    /// The session `id` as the central store receives it, and the station it names
    /// (`None` for a row written before the store named one); `None` when it is gone.
    pub fn session_to_forward(
        &self,
        id: &str,
    ) -> Result<Option<(ForwardedSession, Option<String>)>, StoreError> {
        let conn = self.conn();
        let found = conn
            .query_row(
                &format!("SELECT {SESSION_COLUMNS}, revision, station FROM sessions WHERE id = ?1"),
                [id],
                |r| {
                    let extra = (r.get::<_, i64>(13)?, r.get::<_, Option<String>>(14)?);
                    Ok((decode_session(r), extra))
                },
            )
            .optional()
            .map_err(sql("read a session to forward"))?;
        let Some((row, (revision, station))) = found else {
            return Ok(None);
        };
        let row = row.map_err(StoreError::from)?;
        Ok(Some((ForwardedSession { row, revision }, station)))
    }

    /// The run of `recording` as the central store receives it, and the station it
    /// names; `None` when it is gone.
    pub fn run_to_forward(
        &self,
        recording: &str,
    ) -> Result<Option<(RunRow, Option<String>)>, StoreError> {
        let conn = self.conn();
        let found = conn
            .query_row(
                &format!("SELECT {RUN_COLUMNS}, station FROM runs WHERE recording = ?1"),
                [recording],
                |r| Ok((decode_run(r), r.get::<_, Option<String>>(19)?)),
            )
            .optional()
            .map_err(sql("read a run to forward"))?;
        let Some((row, station)) = found else {
            return Ok(None);
        };
        Ok(Some((row.map_err(StoreError::from)?, station)))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{SessionUpdate, StationId};
    use super::*;

    fn session(id: &str) -> SessionRow {
        SessionRow {
            id: id.into(),
            kind: "program".into(),
            state: "running".into(),
            source_json: "{}".into(),
            record: true,
            recording: None,
            created_ns: 10,
            updated_ns: 10,
            report_json: None,
            error: None,
            operator: None,
            notes: None,
        }
    }

    #[test]
    fn each_write_queues_its_row_in_order_and_only_when_forwarding() {
        let dir = tempfile::tempdir().unwrap();
        let plain = Store::open(&dir.path().join("plain")).unwrap();
        plain.insert_session(&session("a")).unwrap();
        assert_eq!(plain.backlog().unwrap(), Backlog::default());

        let st = StationId::new("bench-1").unwrap();
        let store = Store::open_for(&dir.path().join("fwd"), st, true).unwrap();
        store.insert_session(&session("a")).unwrap();
        store
            .update_session(&SessionUpdate {
                id: "a".into(),
                state: "finished".into(),
                updated_ns: 25,
                recording: Some("a.mcap".into()),
                report_json: None,
                error: None,
            })
            .unwrap();
        let q = store.outbox(10).unwrap();
        assert_eq!(q.len(), 2);
        assert!(q[0].seq < q[1].seq);
        assert_eq!(
            (q[0].kind, q[0].key.as_str(), q[0].enqueued_ns),
            (OutboxKind::Session, "a", 10)
        );
        assert_eq!(q[1].enqueued_ns, 25);
        assert_eq!(
            store.backlog().unwrap(),
            Backlog {
                depth: 2,
                oldest_ns: Some(10)
            }
        );
        let (fwd, station) = store.session_to_forward("a").unwrap().unwrap();
        assert_eq!(fwd.revision, 1, "one update after the insert");
        assert_eq!(fwd.row.state, "finished");
        assert_eq!(station.as_deref(), Some("bench-1"));
        store.outbox_done(q[0].seq).unwrap();
        assert_eq!(store.outbox(10).unwrap(), q[1..]);
        store.outbox_done(q[1].seq).unwrap();
        assert_eq!(store.backlog().unwrap(), Backlog::default());
        assert!(store.session_to_forward("gone").unwrap().is_none());
    }

    #[test]
    fn another_writer_queues_as_the_daemon_set_and_a_first_forward_sends_the_history() {
        let dir = tempfile::tempdir().unwrap();
        // Rows from before the station forwarded.
        {
            let plain = Store::open(dir.path()).unwrap();
            plain.insert_session(&session("old")).unwrap();
        }
        let st = StationId::new("bench-9").unwrap();
        let daemon = Store::open_for(dir.path(), st.clone(), true).unwrap();
        let q = daemon.outbox(10).unwrap();
        assert_eq!(q.len(), 1, "the history is queued once: {q:?}");
        assert_eq!(q[0].key, "old");
        drop(daemon);
        // Opened again for forwarding: nothing queued twice.
        let daemon = Store::open_for(dir.path(), st.clone(), true).unwrap();
        assert_eq!(daemon.backlog().unwrap().depth, 1);
        drop(daemon);
        // `stagecal report`'s store: the daemon's station and forwarding.
        let report = Store::open(dir.path()).unwrap();
        assert_eq!(report.station(), Some(&st));
        report.insert_session(&session("by-report")).unwrap();
        assert_eq!(report.backlog().unwrap().depth, 2);
        let (_, station) = report.session_to_forward("by-report").unwrap().unwrap();
        assert_eq!(station.as_deref(), Some("bench-9"));
    }

    #[test]
    fn a_failed_write_queues_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let st = StationId::new("s").unwrap();
        let store = Store::open_for(dir.path(), st, true).unwrap();
        store.insert_session(&session("a")).unwrap();
        assert!(store.insert_session(&session("a")).is_err(), "a duplicate");
        assert!(store
            .update_session(&SessionUpdate {
                id: "nobody".into(),
                state: "finished".into(),
                updated_ns: 1,
                recording: None,
                report_json: None,
                error: None,
            })
            .is_err());
        assert_eq!(store.backlog().unwrap().depth, 1);
    }

    #[test]
    fn an_entry_of_an_unknown_kind_is_an_error_not_skipped() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open_for(dir.path(), StationId::new("s").unwrap(), true).unwrap();
        store
            .conn()
            .execute(
                "INSERT INTO outbox (kind, key, enqueued_ns) VALUES ('asset', 'x', 1)",
                [],
            )
            .unwrap();
        assert!(matches!(store.outbox(5), Err(StoreError::Corrupt { .. })));
    }
}
