//! Schema migrations of the results store, tracked with `PRAGMA user_version`.
//!
//! Owns: the ordered list [`MIGRATIONS`] (migration `i` takes a database from
//! `user_version = i` to `i + 1`) and [`migrate`], which applies the missing ones, each
//! in its own `IMMEDIATE` transaction together with the bump of `user_version`, so a
//! crash or a failing statement leaves the database at the last complete version.
//!
//! Must not touch: rows (a migration is schema, plus data conversion only where a
//! schema change needs it), connection settings (journal mode, timeouts: those are
//! [`super::Store::open`]'s), and never an entry already released: a released
//! migration is history, a change is a new entry at the end.

use super::StoreError;
use rusqlite::{Connection, TransactionBehavior};

/// Migration 1: the sessions of the daemon and the analyzed runs.
///
/// No SQL `CHECK` on `kind`, `state` or `axis`: the store validates them in Rust on
/// every write ([`super::SESSION_KINDS`], [`super::SESSION_STATES`]), and a new state
/// should not need a table rebuild (SQLite cannot alter a `CHECK`). Not `STRICT`:
/// readers check every value's type themselves and report a damaged row instead of
/// failing, see [`super::RunList`]. No foreign key from `runs.session_id` to
/// `sessions.id`: a run keeps the session id of its recording's header, and a
/// recording may come from another machine or from before this database existed.
const V1: &str = "
CREATE TABLE sessions (
    id          TEXT    NOT NULL PRIMARY KEY,
    kind        TEXT    NOT NULL,
    state       TEXT    NOT NULL,
    source_json TEXT    NOT NULL,
    record      INTEGER NOT NULL,
    recording   TEXT,
    created_ns  INTEGER NOT NULL,
    updated_ns  INTEGER NOT NULL,
    report_json TEXT,
    error       TEXT
);
CREATE INDEX sessions_by_created ON sessions (created_ns);
CREATE INDEX sessions_by_state ON sessions (state, created_ns);

CREATE TABLE runs (
    recording            TEXT    NOT NULL PRIMARY KEY,
    session_id           TEXT,
    axis                 TEXT    NOT NULL,
    started_ns           INTEGER NOT NULL,
    file_size            INTEGER NOT NULL,
    file_mtime_ns        INTEGER NOT NULL,
    analyzed_ns          INTEGER NOT NULL,
    report_json          TEXT    NOT NULL,
    ratio                REAL,
    ratio_ci_lo          REAL,
    ratio_ci_hi          REAL,
    stroke_input_um      REAL,
    stroke_output_um     REAL,
    sd_x_um              REAL,
    sd_y_um              REAL,
    sd_z_um              REAL,
    natural_frequency_hz REAL,
    warnings             INTEGER NOT NULL
);
CREATE INDEX runs_by_started ON runs (started_ns);
CREATE INDEX runs_by_session ON runs (session_id);
";

/// Migration 2: who ran a session and their notes, as its request gave them. Nullable
/// columns added in place: the rows of a version-1 database keep everything and have
/// neither.
const V2: &str = "
ALTER TABLE sessions ADD COLUMN operator TEXT;
ALTER TABLE sessions ADD COLUMN notes TEXT;
";

/// Migration 3: the station a row comes from, a session's revision, the outbox and the
/// store's settings.
///
/// `station` is nullable: the rows of an older database were written before a station
/// was named, and are this database's station's (the one the store is opened for). A
/// session's `revision` counts its updates, so a central store keeps the newest of two
/// forwarded copies however the clock moved. The outbox lists, in order, the rows a
/// central store has yet to receive (`kind` `session` or `run`, `key` the session id or
/// the recording); it is empty when no central store is configured. `settings` keeps
/// the station and whether the store forwards, as the daemon last opened it, so every
/// other writer of the database (`stagecal report`) queues its rows too.
const V3: &str = "
ALTER TABLE sessions ADD COLUMN station TEXT;
ALTER TABLE sessions ADD COLUMN revision INTEGER NOT NULL DEFAULT 0;
ALTER TABLE runs ADD COLUMN station TEXT;
CREATE TABLE outbox (
    seq         INTEGER PRIMARY KEY AUTOINCREMENT,
    kind        TEXT    NOT NULL,
    key         TEXT    NOT NULL,
    enqueued_ns INTEGER NOT NULL
);
CREATE TABLE settings (
    key   TEXT NOT NULL PRIMARY KEY,
    value TEXT NOT NULL
);
";

/// Migration 4: the recordings' uploads to the archive (`[archive] url`).
///
/// One row per recording of the recordings directory, queued when the recording is
/// final: pending while `verified_ns` and `gone_ns` are NULL; `size`, `sha256`,
/// `mtime_ns` and `object` are what was verified in the archive (the local file may be
/// removed only while it still has that size and time); `removed_ns` when the local
/// copy was removed (`keep_local_days`); `gone_ns` when the local file disappeared
/// before its upload (nothing left to send); `started` once this data directory began
/// writing the object (an object found at the key before that is another's).
const V4: &str = "
CREATE TABLE uploads (
    recording   TEXT    NOT NULL PRIMARY KEY,
    queued_ns   INTEGER NOT NULL,
    attempts    INTEGER NOT NULL DEFAULT 0,
    last_error  TEXT,
    size        INTEGER,
    sha256      TEXT,
    mtime_ns    INTEGER,
    object      TEXT,
    verified_ns INTEGER,
    removed_ns  INTEGER,
    gone_ns     INTEGER,
    started     INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX uploads_by_queued ON uploads (queued_ns);
";

/// Migration 5: the daemon's users, its certificates and its audit log.
///
/// A user row keeps a salted SHA-256 of the token, never the token (`users::Credential`).
/// The audit log is a hash chain (`store::audit`): each entry holds the hash of the one
/// before; the triggers refuse an update, a delete or a replacing insert (`INSERT OR
/// REPLACE` deletes without firing delete triggers), and what gets past them (a changed
/// file, dropped triggers, which `Store::open` puts back and says so) breaks the chain.
/// A certificate is a draft until signed; the triggers make an issued row unchangeable
/// and undeletable by anything that writes SQL, stagecal or not (a correction is a new
/// certificate naming the one it replaces).
const V5: &str = "
CREATE TABLE users (
    name       TEXT    NOT NULL PRIMARY KEY,
    role       TEXT    NOT NULL,
    token_id   TEXT    NOT NULL UNIQUE,
    salt       TEXT    NOT NULL,
    digest     TEXT    NOT NULL,
    created_ns INTEGER NOT NULL
);
CREATE TABLE certificates (
    number      TEXT    NOT NULL PRIMARY KEY,
    state       TEXT    NOT NULL,
    request     TEXT    NOT NULL,
    recordings  TEXT    NOT NULL,
    replaces    TEXT,
    drafted_by  TEXT,
    drafted_ns  INTEGER NOT NULL,
    signed_by   TEXT,
    signer_role TEXT,
    signed_ns   INTEGER,
    pdf         BLOB    NOT NULL,
    pdf_sha256  TEXT    NOT NULL
);
CREATE TABLE audit (
    seq     INTEGER NOT NULL PRIMARY KEY,
    at_ns   INTEGER NOT NULL,
    who     TEXT    NOT NULL,
    action  TEXT    NOT NULL,
    outcome TEXT    NOT NULL,
    prev    TEXT    NOT NULL,
    hash    TEXT    NOT NULL
);
";

/// Migration 6: every analysis of a recording kept, as its numbered revisions.
///
/// `runs` holds a recording's latest analysis (what the routes and the night read); a
/// new analysis that gives another report is a new revision here instead of a lost
/// old one, and a certificate names the revision it rests on. The triggers refuse an
/// update, a delete or a replacing insert; the runs of an older store become their
/// recordings' first revisions.
const V6: &str = "
CREATE TABLE run_revisions (
    recording   TEXT    NOT NULL,
    revision    INTEGER NOT NULL,
    analyzed_ns INTEGER NOT NULL,
    report_json TEXT    NOT NULL,
    PRIMARY KEY (recording, revision)
);
INSERT INTO run_revisions (recording, revision, analyzed_ns, report_json)
    SELECT recording, 1, analyzed_ns, report_json FROM runs;
";

/// Migration 7: each revision keeps the capture settings and the stagecal version
/// that made it, so that it can be analysed again as it was made: analysed with
/// today's `[capture]`, a revision of other settings would differ without anything
/// having been changed. The revisions of an older store keep none (`NULL`).
const V7: &str = "
ALTER TABLE run_revisions ADD COLUMN capture_json TEXT;
ALTER TABLE run_revisions ADD COLUMN software TEXT;
";

/// A guard: a trigger that keeps what was written as it was, by name, with the schema
/// version that made it.
pub struct Guard {
    /// The trigger's name.
    pub name: &'static str,
    /// The migration that made it: a store at this version or later had it.
    pub since: i64,
    /// Its `CREATE TRIGGER`.
    pub create: &'static str,
}

/// The triggers that keep issued certificates, the audit log and the runs' revisions
/// as they were written (`Store::open` creates a missing one, and says so when the
/// database had it before: someone dropped it).
pub const GUARDS: &[Guard] = &[
    Guard {
        name: "certificates_issued_never_change",
        since: 5,
        create: "CREATE TRIGGER certificates_issued_never_change BEFORE UPDATE ON certificates
WHEN OLD.state = 'issued'
BEGIN SELECT RAISE(ABORT, 'an issued certificate never changes'); END;",
    },
    Guard {
        name: "certificates_issued_never_go",
        since: 5,
        create: "CREATE TRIGGER certificates_issued_never_go BEFORE DELETE ON certificates
WHEN OLD.state = 'issued'
BEGIN SELECT RAISE(ABORT, 'an issued certificate is never deleted'); END;",
    },
    Guard {
        name: "certificates_issued_never_replaced",
        since: 5,
        create: "CREATE TRIGGER certificates_issued_never_replaced BEFORE INSERT ON certificates
WHEN EXISTS (SELECT 1 FROM certificates WHERE number = NEW.number AND state = 'issued')
BEGIN SELECT RAISE(ABORT, 'an issued certificate is never replaced'); END;",
    },
    Guard {
        name: "audit_is_append_only_update",
        since: 5,
        create: "CREATE TRIGGER audit_is_append_only_update BEFORE UPDATE ON audit
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;",
    },
    Guard {
        name: "audit_is_append_only_delete",
        since: 5,
        create: "CREATE TRIGGER audit_is_append_only_delete BEFORE DELETE ON audit
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;",
    },
    Guard {
        name: "audit_is_append_only_replace",
        since: 5,
        create: "CREATE TRIGGER audit_is_append_only_replace BEFORE INSERT ON audit
WHEN EXISTS (SELECT 1 FROM audit WHERE seq = NEW.seq)
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;",
    },
    Guard {
        name: "run_revisions_never_change",
        since: 6,
        create: "CREATE TRIGGER run_revisions_never_change BEFORE UPDATE ON run_revisions
BEGIN SELECT RAISE(ABORT, 'a run revision never changes: a new analysis is a new revision'); END;",
    },
    Guard {
        name: "run_revisions_never_go",
        since: 6,
        create: "CREATE TRIGGER run_revisions_never_go BEFORE DELETE ON run_revisions
BEGIN SELECT RAISE(ABORT, 'a run revision is never deleted'); END;",
    },
    Guard {
        name: "run_revisions_never_replaced",
        since: 6,
        create: "CREATE TRIGGER run_revisions_never_replaced BEFORE INSERT ON run_revisions
WHEN EXISTS (SELECT 1 FROM run_revisions WHERE recording = NEW.recording AND revision = NEW.revision)
BEGIN SELECT RAISE(ABORT, 'a run revision is never replaced'); END;",
    },
];

/// The migrations in order; the schema version of this code is their number.
pub const MIGRATIONS: &[&str] = &[V1, V2, V3, V4, V5, V6, V7];

/// The schema version this code reads and writes (`MIGRATIONS.len()`).
pub const SUPPORTED_VERSION: i64 = MIGRATIONS.len() as i64;

/// Brings `conn` to [`SUPPORTED_VERSION`] and returns the version it is at.
///
/// A database newer than the code is [`StoreError::TooNew`] and is left as it is.
pub fn migrate(conn: &mut Connection) -> Result<i64, StoreError> {
    migrate_with(conn, MIGRATIONS)
}

/// [`migrate`] with an explicit list (tests use a list with a failing entry).
///
/// The version is read inside each `IMMEDIATE` transaction, so two processes opening
/// a fresh database at once do not both apply the same migration: the second waits
/// for the write lock (busy timeout), then sees the new version and stops.
pub(crate) fn migrate_with(conn: &mut Connection, migrations: &[&str]) -> Result<i64, StoreError> {
    let supported = i64::try_from(migrations.len()).unwrap_or(i64::MAX);
    loop {
        let tx = conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|source| StoreError::Sqlite {
                op: "begin migration",
                source,
            })?;
        let version = user_version(&tx)?;
        if version > supported {
            return Err(StoreError::TooNew {
                found: version,
                supported,
            });
        }
        if version < 0 {
            // Only a hand-set user_version can be negative; no migration knows it.
            return Err(StoreError::Corrupt {
                what: format!("PRAGMA user_version is {version}, below 0"),
            });
        }
        let Some(sql) = usize::try_from(version)
            .ok()
            .and_then(|v| migrations.get(v))
        else {
            // At the supported version: nothing to do (dropping `tx` rolls back the
            // empty transaction).
            return Ok(version);
        };
        tx.execute_batch(sql).map_err(|source| StoreError::Sqlite {
            op: "apply migration",
            source,
        })?;
        tx.pragma_update(None, "user_version", version + 1)
            .map_err(|source| StoreError::Sqlite {
                op: "set user_version",
                source,
            })?;
        tx.commit().map_err(|source| StoreError::Sqlite {
            op: "commit migration",
            source,
        })?;
    }
}

/// Creates each of [`GUARDS`] that `conn` lacks; returns the names of those missing
/// from a database that had them (at the guard's version or later before this open:
/// `found`), which someone dropped.
pub fn restore_guards(conn: &Connection, found: i64) -> Result<Vec<&'static str>, StoreError> {
    let mut dropped = Vec::new();
    for Guard {
        name,
        since,
        create,
    } in GUARDS
    {
        if !has_trigger(conn, name)? {
            conn.execute_batch(create)
                .map_err(|source| StoreError::Sqlite {
                    op: "create a trigger",
                    source,
                })?;
            if found >= *since {
                dropped.push(*name);
            }
        }
    }
    Ok(dropped)
}

/// The names of [`GUARDS`] that a store at its version should have and lacks.
pub fn missing_guards(conn: &Connection) -> Result<Vec<&'static str>, StoreError> {
    let version = user_version(conn)?;
    let mut missing = Vec::new();
    for g in GUARDS.iter().filter(|g| g.since <= version) {
        if !has_trigger(conn, g.name)? {
            missing.push(g.name);
        }
    }
    Ok(missing)
}

fn has_trigger(conn: &Connection, name: &str) -> Result<bool, StoreError> {
    conn.query_row(
        "SELECT EXISTS (SELECT 1 FROM sqlite_master WHERE type = 'trigger' AND name = ?1)",
        [name],
        |r| r.get(0),
    )
    .map_err(|source| StoreError::Sqlite {
        op: "read the store's triggers",
        source,
    })
}

/// `PRAGMA user_version` of `conn`.
pub fn user_version(conn: &Connection) -> Result<i64, StoreError> {
    conn.pragma_query_value(None, "user_version", |row| row.get(0))
        .map_err(|source| StoreError::Sqlite {
            op: "read user_version",
            source,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tables(conn: &Connection) -> Vec<String> {
        let mut stmt = conn
            .prepare("SELECT name FROM sqlite_schema WHERE type = 'table' ORDER BY name")
            .unwrap();
        let names = stmt.query_map([], |r| r.get(0)).unwrap();
        names.collect::<Result<_, _>>().unwrap()
    }

    #[test]
    fn empty_database_migrates_to_the_supported_version_and_rerun_is_a_no_op() {
        let mut conn = Connection::open_in_memory().unwrap();
        assert_eq!(user_version(&conn).unwrap(), 0);
        assert_eq!(migrate(&mut conn).unwrap(), SUPPORTED_VERSION);
        assert_eq!(user_version(&conn).unwrap(), SUPPORTED_VERSION);
        assert_eq!(
            tables(&conn),
            [
                "audit",
                "certificates",
                "outbox",
                "run_revisions",
                "runs",
                "sessions",
                "settings",
                "sqlite_sequence",
                "uploads",
                "users"
            ]
        );
        // A second run finds nothing to do and does not fail on existing tables.
        assert_eq!(migrate(&mut conn).unwrap(), SUPPORTED_VERSION);
    }

    #[test]
    fn a_failing_migration_rolls_back_and_keeps_the_previous_version() {
        let mut conn = Connection::open_in_memory().unwrap();
        let broken = "CREATE TABLE half_done (a INTEGER); THIS IS NOT SQL;";
        let err = migrate_with(&mut conn, &[V1, broken]).unwrap_err();
        assert!(
            matches!(
                err,
                StoreError::Sqlite {
                    op: "apply migration",
                    ..
                }
            ),
            "{err:?}"
        );
        assert_eq!(user_version(&conn).unwrap(), 1);
        assert_eq!(
            tables(&conn),
            ["runs", "sessions"],
            "the broken step left nothing"
        );
    }

    #[test]
    fn newer_database_is_too_new_and_untouched() {
        let mut conn = Connection::open_in_memory().unwrap();
        conn.pragma_update(None, "user_version", SUPPORTED_VERSION + 3)
            .unwrap();
        let err = migrate(&mut conn).unwrap_err();
        assert!(
            matches!(err, StoreError::TooNew { found, supported } if found == SUPPORTED_VERSION + 3 && supported == SUPPORTED_VERSION),
            "{err:?}"
        );
        assert!(tables(&conn).is_empty());
    }

    #[test]
    fn negative_user_version_is_corrupt() {
        let mut conn = Connection::open_in_memory().unwrap();
        conn.pragma_update(None, "user_version", -1).unwrap();
        assert!(matches!(
            migrate(&mut conn),
            Err(StoreError::Corrupt { .. })
        ));
    }
}
