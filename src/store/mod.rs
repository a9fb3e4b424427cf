//! The results history: every session of the daemon and every analyzed recording, in
//! an SQLite database in the data directory (`<data_dir>/stagecal.sqlite`).
//!
//! Owns: the database file, its connection settings (WAL journal, busy timeout,
//! foreign keys on), its schema ([`migrations`], tracked with `PRAGMA user_version`;
//! a database newer than the code is [`StoreError::TooNew`], never downgraded) and
//! every SQL statement run on it. Each session is a row of `sessions`; each analyzed
//! recording a row of `runs` keyed by the recording's file name, holding the report
//! JSON and its key figures as columns so that history queries need no JSON.
//!
//! Must not touch: the analysis (it stores [`crate::report::RunReport`]s, it computes
//! nothing), the recordings themselves, and the clock (every timestamp is the
//! caller's). It is synchronous: the daemon calls it directly for single-row writes
//! or from `tokio::task::spawn_blocking`. One [`Store`] holds one connection for
//! writes behind a mutex, so it is `Send + Sync` and writes from many threads run one
//! at a time, and one for the reads the daemon serves, so that a write waiting for
//! another process's lock holds no read; other processes (a second daemon, the
//! `sqlite3` shell) coordinate through WAL and the busy timeout.
//!
//! Reading checks every stored value's type rather than trusting the schema: a row
//! damaged by hand is [`StoreError::Corrupt`] for a single-row read, and one entry of
//! [`RunList::problems`] in a listing, which goes on with the other rows.
#![deny(missing_docs)]

pub mod audit;
pub mod central;
mod certificates;
pub mod forward;
pub mod migrations;
mod outbox;
pub mod revisions;
mod rows;
pub mod station;
mod uploads;
pub mod users;

pub use audit::{check_chain, AuditEntry, ChainBreak};
pub use certificates::{CertificateRow, CertificateStoreError, Signature};
pub use outbox::{Backlog, ForwardedSession, OutboxEntry, OutboxKind};
pub use revisions::{Recorded, RunRevision};
pub use rows::{RunList, RunRow, SessionRow, SessionUpdate, SESSION_KINDS, SESSION_STATES};
pub use station::{StationConfig, StationError, StationId, StoreConfig, StoreTarget};
pub use uploads::{Upload, Verified};
pub use users::{StoredUser, User, UserChange, UserError};

use rows::{decode_run, decode_session, int, real, DamagedRow, RUN_COLUMNS, SESSION_COLUMNS};
use rusqlite::{params, Connection, OptionalExtension};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

/// The database's file name inside the data directory.
pub const DB_FILE: &str = "stagecal.sqlite";

/// How long a statement waits for another connection's lock before failing with
/// `SQLITE_BUSY`. Writes here are single rows (milliseconds); the wait covers another
/// process holding the write lock through a WAL checkpoint on a slow disk.
pub const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// An error of the results store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The data directory could not be created.
    #[error("cannot create the data directory {}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The database file could not be opened or set up (not a database, no access).
    #[error("cannot open the results database {}", path.display())]
    Open {
        /// The database file.
        path: PathBuf,
        /// Why.
        #[source]
        source: rusqlite::Error,
    },
    /// An SQLite statement failed.
    #[error("results database: {op} failed")]
    Sqlite {
        /// What the store was doing.
        op: &'static str,
        /// Why.
        #[source]
        source: rusqlite::Error,
    },
    /// The database is at an older schema than this code's, and is to be read as it
    /// is (`Store::open_to_check`), not migrated.
    #[error("the results database has schema version {found}, older than the {supported} of this stagecal; it is checked as it is, not migrated: start this stagecal's daemon on it once (it migrates at start), then check it")]
    Older {
        /// The database's `user_version`.
        found: i64,
        /// The version this code reads.
        supported: i64,
    },
    /// The database was written by a newer stagecal.
    #[error("the results database has schema version {found}, newer than the {supported} this stagecal supports; upgrade stagecal")]
    TooNew {
        /// The database's `user_version`.
        found: i64,
        /// The newest version this code knows.
        supported: i64,
    },
    /// A session with this id exists already.
    #[error("a session with id '{id}' exists already")]
    Duplicate {
        /// The id.
        id: String,
    },
    /// No session has this id.
    #[error("no session with id '{id}'")]
    NotFound {
        /// The id.
        id: String,
    },
    /// A stored row or setting cannot be read (damaged outside stagecal).
    #[error("results database is damaged: {what}")]
    Corrupt {
        /// The row (its key or rowid), the column and what is wrong.
        what: String,
    },
    /// The store's file is no longer the one it opened (deleted, or replaced by
    /// another file): what is written from now on is lost at the next start.
    #[error("the results database {} was deleted or replaced while the daemon ran; what is stored from now on is lost at the next start (restart the daemon)", path.display())]
    Replaced {
        /// The database file.
        path: PathBuf,
    },
    /// The database does not answer a query.
    #[error("the results database does not answer: {source}")]
    Unresponsive {
        /// Why.
        #[source]
        source: rusqlite::Error,
    },
    /// A write has held the store's connection for over a second: it waits for the
    /// database's write lock, which another process holds (its own work is
    /// milliseconds).
    #[error("a write has waited {secs:.0} s for the results database's write lock (another process holds it?); past the {} s busy timeout it fails, or waits to be written again", BUSY_TIMEOUT.as_secs())]
    Waiting {
        /// How long, s.
        secs: f64,
    },
    /// A value to be written was refused before it reached the database.
    #[error("cannot store {column} = '{value}': it {reason}")]
    Invalid {
        /// The column.
        column: &'static str,
        /// The value (shortened).
        value: String,
        /// What is wrong with it.
        reason: &'static str,
    },
}

/// A damaged row read alone is the read's error (a listing keeps it as a problem).
impl StoreError {
    /// Whether the cause is the data directory or its database as the user gave them
    /// (exit 2): a directory that cannot be made, a file that cannot be opened as a
    /// store (a directory, no database, a link, no permission), a schema of another
    /// version. A query that fails on a store that opened is not (exit 1).
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            StoreError::CreateDir { .. }
                | StoreError::Open { .. }
                | StoreError::TooNew { .. }
                | StoreError::Older { .. }
        )
    }
}

impl StoreError {
    /// Whether the database was busy: another connection held its write lock past
    /// the busy timeout. The same write may succeed once it goes.
    pub fn is_busy(&self) -> bool {
        match self {
            StoreError::Sqlite {
                source: rusqlite::Error::SqliteFailure(e, _),
                ..
            } => matches!(
                e.code,
                rusqlite::ErrorCode::DatabaseBusy | rusqlite::ErrorCode::DatabaseLocked
            ),
            StoreError::Waiting { .. } => true,
            _ => false,
        }
    }
}

impl From<DamagedRow> for StoreError {
    fn from(row: DamagedRow) -> StoreError {
        StoreError::Corrupt {
            what: row.to_string(),
        }
    }
}

/// Runs `record` once per store, in a write transaction of its own marked by the
/// settings key `flag`, so that two processes opening the store do not both run it.
/// The flag is read first without the write lock: a store that has it takes none.
fn once(
    conn: &mut Connection,
    flag: &str,
    what: &'static str,
    record: impl FnOnce(&rusqlite::Transaction<'_>) -> Result<(), StoreError>,
) -> Result<(), StoreError> {
    let set = |c: &Connection| {
        c.query_row("SELECT value FROM settings WHERE key = ?1", [flag], |r| {
            r.get::<_, String>(0)
        })
        .optional()
        .map(|v| v.is_some())
        .map_err(sql("read the settings"))
    };
    if set(conn)? {
        return Ok(());
    }
    let tx = conn
        .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)
        .map_err(sql(what))?;
    if set(&tx)? {
        return Ok(());
    }
    record(&tx)?;
    tx.execute("INSERT INTO settings (key, value) VALUES (?1, '1')", [flag])
        .map_err(sql("write the settings"))?;
    tx.commit().map_err(sql(what))
}

/// Shorthand for mapping a rusqlite error of operation `op`.
fn sql(op: &'static str) -> impl FnOnce(rusqlite::Error) -> StoreError {
    move |source| StoreError::Sqlite { op, source }
}

/// The results store: one SQLite connection for writes behind a mutex, and one for
/// reads.
#[derive(Debug)]
pub struct Store {
    /// The connection; every call takes the lock for its statements.
    conn: Mutex<Connection>,
    /// A second connection to the same file, for the reads the daemon serves (`None`
    /// in memory, or opened only to be checked): in WAL mode it reads while another
    /// process holds the write lock, so a write of this store waiting out its busy
    /// timeout (holding `conn`) keeps no session list, token lookup or log read
    /// waiting behind it. It never writes (`query_only`).
    reader: Option<Mutex<Connection>>,
    /// Since when `conn` has been held, ns since the Unix epoch (0: it is not).
    held_since_ns: std::sync::atomic::AtomicU64,
    /// The database file, `None` in memory.
    path: Option<PathBuf>,
    /// The file's (device, inode) when it was opened: a file deleted or replaced under
    /// the daemon no longer matches.
    identity: Option<(u64, u64)>,
    /// The station whose rows these are (written in each row's `station` column), when
    /// the store was opened for one.
    station: Option<StationId>,
    /// Whether each write also queues its row in the outbox, for a central store.
    forward: bool,
}

/// The store's write connection, held: the time it was taken is cleared when it goes.
struct Held<'a> {
    guard: MutexGuard<'a, Connection>,
    since: &'a std::sync::atomic::AtomicU64,
}

impl std::ops::Deref for Held<'_> {
    type Target = Connection;
    fn deref(&self) -> &Connection {
        &self.guard
    }
}

impl std::ops::DerefMut for Held<'_> {
    fn deref_mut(&mut self) -> &mut Connection {
        &mut self.guard
    }
}

impl Drop for Held<'_> {
    fn drop(&mut self) {
        self.since.store(0, std::sync::atomic::Ordering::Relaxed);
    }
}

/// A connection to read on: the reader, or the write connection in memory.
enum Reading<'a> {
    Own(MutexGuard<'a, Connection>),
    Shared(Held<'a>),
}

impl std::ops::Deref for Reading<'_> {
    type Target = Connection;
    fn deref(&self) -> &Connection {
        match self {
            Reading::Own(g) => g,
            Reading::Shared(h) => h,
        }
    }
}

/// Creates `path` empty, readable and writable by its owner only, when it is missing:
/// the store holds the users' credentials, the audit log and the certificates, and
/// SQLite gives its WAL and shared-memory files the database file's mode. An existing
/// file keeps the mode it has (a lab may have given a group its reading on purpose).
/// A symbolic link in its place is refused: SQLite would follow it, and make the store
/// (mode and all) wherever it points.
fn create_private(path: &Path) -> Result<(), rusqlite::Error> {
    use std::os::unix::fs::OpenOptionsExt;
    let cannot = |why: String| {
        rusqlite::Error::SqliteFailure(
            rusqlite::ffi::Error::new(rusqlite::ffi::SQLITE_CANTOPEN),
            Some(why),
        )
    };
    if std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink()) {
        return Err(cannot(format!(
            "{} is a symbolic link: the store is a regular file of the data directory, never a link",
            path.display()
        )));
    }
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
    {
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
        Err(e) => Err(cannot(format!("cannot create {}: {e}", path.display()))),
    }
}

impl Store {
    /// Opens (creating when missing) `data_dir` and `data_dir/stagecal.sqlite`, sets
    /// WAL mode, the busy timeout and foreign keys, and migrates the schema. Its rows
    /// name the station, and are queued for the central store, as the daemon last set
    /// them ([`Store::open_for`]): a database no daemon has opened for a station names
    /// none and queues nothing.
    pub fn open(data_dir: &Path) -> Result<Store, StoreError> {
        let mut store = Store::open_inner(data_dir)?;
        let (station, forward) = outbox::settings(&store.conn())?;
        store.station = station;
        store.forward = forward;
        Ok(store)
    }

    /// [`Store::open`] for `station`: every row written names it, and with `forward`
    /// every write also queues its row in the outbox, in the same transaction, for the
    /// central store ([`forward`]). Both are kept in the database for its other writers.
    /// When the store forwards for the first time, every row it holds is queued once
    /// (a station that joins a central store sends its history).
    pub fn open_for(
        data_dir: &Path,
        station: StationId,
        forward: bool,
    ) -> Result<Store, StoreError> {
        let mut store = Store::open_inner(data_dir)?;
        outbox::set_settings(&mut store.conn(), &station, forward)?;
        store.station = Some(station);
        store.forward = forward;
        Ok(store)
    }

    fn open_inner(data_dir: &Path) -> Result<Store, StoreError> {
        crate::datadir::create_own_dir(data_dir).map_err(|source| StoreError::CreateDir {
            path: data_dir.to_path_buf(),
            source,
        })?;
        let path = data_dir.join(DB_FILE);
        let open_err = |source| StoreError::Open {
            path: path.clone(),
            source,
        };
        create_private(&path).map_err(open_err)?;
        let mut conn = Connection::open(&path).map_err(open_err)?;
        // The first statement reads the file: a file that is not a database fails here.
        configure(&conn).map_err(open_err)?;
        // Refuse a newer database before changing anything in it (journal mode
        // included); `migrate` checks again inside its transaction.
        let found = migrations::user_version(&conn)?;
        if found > migrations::SUPPORTED_VERSION {
            return Err(StoreError::TooNew {
                found,
                supported: migrations::SUPPORTED_VERSION,
            });
        }
        let mode: String = conn
            .query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))
            .map_err(open_err)?;
        if !mode.eq_ignore_ascii_case("wal") {
            // Still a working database (e.g. a file system without shared memory),
            // only readers block writers; worth knowing, not worth refusing to start.
            tracing::warn!(path = %path.display(), journal_mode = %mode, "results database is not in WAL mode");
        }
        migrations::migrate(&mut conn)?;
        revisions::record_migrated(&mut conn)?;
        users::record_present(&mut conn)?;
        // A guard missing from a store that had it was dropped by hand, and what was
        // changed meanwhile is for the chain and `verify --store` to show.
        for name in migrations::restore_guards(&conn, found)? {
            tracing::error!(path = %path.display(), trigger = name, "the store's guard {name} was missing (dropped outside stagecal): made again; run `stagecal verify --store` to see what was changed without it");
        }
        let identity = file_identity(&path);
        let reader = Connection::open(&path)
            .and_then(|r| {
                configure(&r)?;
                r.pragma_update(None, "query_only", true)?;
                Ok(r)
            })
            .map_err(open_err)?;
        Ok(Store {
            conn: Mutex::new(conn),
            reader: Some(Mutex::new(reader)),
            held_since_ns: Default::default(),
            path: Some(path),
            identity,
            station: None,
            forward: false,
        })
    }

    /// Writes the WAL's pages into the database file and empties the WAL (SQLite's
    /// `wal_checkpoint(TRUNCATE)`): afterwards the database file alone holds every row
    /// committed. A reader of another process still on an old snapshot keeps it from
    /// finishing; then the rest waits for the next checkpoint, as SQLite's own.
    pub fn checkpoint(&self) -> Result<(), StoreError> {
        let conn = self.conn();
        conn.query_row("PRAGMA wal_checkpoint(TRUNCATE)", [], |r| {
            r.get::<_, i64>(0)
        })
        .map(|_| ())
        .map_err(sql("checkpoint the WAL"))
    }

    /// Whether the store can still be used: its file is the one opened (not deleted or
    /// replaced under the daemon, which would lose every later write at the next
    /// start) and it answers a query. The error says what is wrong, naming the file.
    pub fn health(&self) -> Result<(), StoreError> {
        if let Some(path) = &self.path {
            let now = file_identity(path);
            if now.is_none() || now != self.identity {
                return Err(StoreError::Replaced { path: path.clone() });
            }
        }
        let since = self
            .held_since_ns
            .load(std::sync::atomic::Ordering::Relaxed);
        let secs = crate::clock::now_ns().saturating_sub(since) as f64 / 1e9;
        if since > 0 && secs > 1.0 {
            return Err(StoreError::Waiting { secs });
        }
        // On the reader, which no write holds. In memory, the one connection may be
        // held by a write: that is a store in use, not an unusable one, and health
        // answers without waiting behind it.
        let conn = match &self.reader {
            Some(r) => crate::sync::lock(r, "results store reader"),
            None => match crate::sync::try_lock(&self.conn, "results store") {
                Some(c) => c,
                None => return Ok(()),
            },
        };
        conn.query_row("SELECT count(*) FROM sqlite_master", [], |r| {
            r.get::<_, i64>(0)
        })
        .map(|_| ())
        .map_err(|source| StoreError::Unresponsive { source })
    }

    /// The store of `data_dir` opened to be checked, never changed: read-only, no
    /// migration, no guard made again (a missing one is evidence, and `Store::open`
    /// would put it back). Refuses a store at another schema than this code's. Returns
    /// the names of the guards the store should have and lacks: dropped outside
    /// stagecal.
    pub fn open_to_check(data_dir: &Path) -> Result<(Store, Vec<&'static str>), StoreError> {
        let path = data_dir.join(DB_FILE);
        let open_err = |source| StoreError::Open {
            path: path.clone(),
            source,
        };
        let conn = Connection::open_with_flags(
            &path,
            rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(open_err)?;
        conn.busy_timeout(BUSY_TIMEOUT).map_err(open_err)?;
        // A file that is not an SQLite database fails here.
        conn.pragma_query_value(None, "schema_version", |r| r.get::<_, i64>(0))
            .map_err(open_err)?;
        let found = migrations::user_version(&conn)?;
        let supported = migrations::SUPPORTED_VERSION;
        if found > supported {
            return Err(StoreError::TooNew { found, supported });
        }
        if found < supported {
            return Err(StoreError::Older { found, supported });
        }
        let missing = migrations::missing_guards(&conn)?;
        let identity = file_identity(&path);
        Ok((
            Store {
                conn: Mutex::new(conn),
                reader: None,
                held_since_ns: Default::default(),
                path: Some(path),
                identity,
                station: None,
                forward: false,
            },
            missing,
        ))
    }

    /// A store in memory (tests, `--no-history`): the same schema, gone on drop.
    pub fn open_in_memory() -> Result<Store, StoreError> {
        let open_err = |source| StoreError::Open {
            path: PathBuf::from(":memory:"),
            source,
        };
        let mut conn = Connection::open_in_memory().map_err(open_err)?;
        configure(&conn).map_err(open_err)?;
        migrations::migrate(&mut conn)?;
        revisions::record_migrated(&mut conn)?;
        users::record_present(&mut conn)?;
        migrations::restore_guards(&conn, 0)?;
        Ok(Store {
            conn: Mutex::new(conn),
            reader: None,
            held_since_ns: Default::default(),
            path: None,
            identity: None,
            station: None,
            forward: false,
        })
    }

    /// The database file, `None` for a store in memory.
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// The schema version of the database (`PRAGMA user_version`).
    pub fn schema_version(&self) -> Result<i64, StoreError> {
        migrations::user_version(&self.conn())
    }

    /// The connection. A panic of another thread while it held the lock cannot leave
    /// the connection half-changed (a statement is atomic and an open transaction
    /// rolls back on drop), so a poisoned lock is taken over rather than propagated.
    /// Whether another connection holds the database's write lock now, asked without
    /// waiting and without this store's own connection (which a caller may need for
    /// reads meanwhile): a connection of its own tries `BEGIN IMMEDIATE` with no busy
    /// timeout. `false` for an in-memory store, or when the question cannot be asked
    /// (the write itself then says what is wrong).
    pub fn write_lock_held_elsewhere(&self) -> bool {
        let Some(path) = &self.path else {
            return false;
        };
        let Ok(c) = Connection::open_with_flags(
            path,
            rusqlite::OpenFlags::SQLITE_OPEN_READ_WRITE | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
        ) else {
            return false;
        };
        let _ = c.busy_timeout(Duration::ZERO);
        match c.execute_batch("BEGIN IMMEDIATE; ROLLBACK;") {
            Ok(()) => false,
            Err(rusqlite::Error::SqliteFailure(e, _)) => matches!(
                e.code,
                rusqlite::ErrorCode::DatabaseBusy | rusqlite::ErrorCode::DatabaseLocked
            ),
            Err(_) => false,
        }
    }

    /// Waits at most `d` for another connection's lock (tests of what the daemon does
    /// past [`BUSY_TIMEOUT`], without waiting that long).
    #[cfg(test)]
    pub(crate) fn set_busy_timeout(&self, d: Duration) {
        let _ = self.conn().busy_timeout(d);
    }

    /// The connection for reads: the reader, or the one connection in memory.
    fn read(&self) -> Reading<'_> {
        match &self.reader {
            Some(r) => Reading::Own(crate::sync::lock(r, "results store reader")),
            None => Reading::Shared(self.conn()),
        }
    }

    fn conn(&self) -> Held<'_> {
        let guard = crate::sync::lock(&self.conn, "results store");
        self.held_since_ns
            .store(crate::clock::now_ns(), std::sync::atomic::Ordering::Relaxed);
        Held {
            guard,
            since: &self.held_since_ns,
        }
    }

    // -----------------------------------------------------------------------------
    // Sessions.

    /// Inserts a new session; [`StoreError::Duplicate`] if its id exists already.
    pub fn insert_session(&self, s: &SessionRow) -> Result<(), StoreError> {
        rows::check_session(s)?;
        let created = int("created_ns", s.created_ns)?;
        let updated = int("updated_ns", s.updated_ns)?;
        let mut conn = self.conn();
        let tx = conn.transaction().map_err(sql("insert session"))?;
        let n = tx
            .execute(
                "INSERT INTO sessions (id, kind, state, source_json, record, recording, created_ns, updated_ns, report_json, error, operator, notes, station)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13)
                 ON CONFLICT (id) DO NOTHING",
                params![s.id, s.kind, s.state, s.source_json, s.record, s.recording, created, updated, s.report_json, s.error, s.operator, s.notes, self.station_name()],
            )
            .map_err(sql("insert session"))?;
        if n == 0 {
            return Err(StoreError::Duplicate { id: s.id.clone() });
        }
        self.queue(&tx, OutboxKind::Session, &s.id, updated)?;
        tx.commit().map_err(sql("insert session"))
    }

    /// Changes a session's state and time, and each of `recording`, `report_json`
    /// and `error` that is `Some`; [`StoreError::NotFound`] for an unknown id.
    pub fn update_session(&self, u: &SessionUpdate) -> Result<(), StoreError> {
        rows::check_update(u)?;
        let updated = int("updated_ns", u.updated_ns)?;
        let mut conn = self.conn();
        let tx = conn.transaction().map_err(sql("update session"))?;
        let n = tx
            .execute(
                "UPDATE sessions SET state = ?2, updated_ns = ?3,
                     recording = COALESCE(?4, recording),
                     report_json = COALESCE(?5, report_json),
                     error = COALESCE(?6, error),
                     revision = revision + 1
                 WHERE id = ?1",
                params![u.id, u.state, updated, u.recording, u.report_json, u.error],
            )
            .map_err(sql("update session"))?;
        if n == 0 {
            return Err(StoreError::NotFound { id: u.id.clone() });
        }
        self.queue(&tx, OutboxKind::Session, &u.id, updated)?;
        tx.commit().map_err(sql("update session"))
    }

    /// The session with `id`, if any.
    pub fn get_session(&self, id: &str) -> Result<Option<SessionRow>, StoreError> {
        let conn = self.read();
        let found = conn
            .query_row(
                &format!("SELECT {SESSION_COLUMNS} FROM sessions WHERE id = ?1"),
                [id],
                |row| Ok(decode_session(row)),
            )
            .optional()
            .map_err(sql("get session"))?;
        found.transpose().map_err(StoreError::from)
    }

    /// All sessions, newest (by `created_ns`) first.
    pub fn list_sessions(&self) -> Result<Vec<SessionRow>, StoreError> {
        self.sessions_where("1", &[])
    }

    /// The sessions in `state`, newest first (e.g. `running` at startup, to mark
    /// them `interrupted`).
    pub fn sessions_in_state(&self, state: &str) -> Result<Vec<SessionRow>, StoreError> {
        self.sessions_where("state = ?1", &[&state])
    }

    /// The sessions matching `filter`, newest first; a damaged row is an error.
    fn sessions_where(
        &self,
        filter: &str,
        args: &[&dyn rusqlite::ToSql],
    ) -> Result<Vec<SessionRow>, StoreError> {
        let conn = self.read();
        let mut stmt = conn
            .prepare(&format!(
                "SELECT {SESSION_COLUMNS} FROM sessions WHERE {filter} ORDER BY created_ns DESC, rowid DESC"
            ))
            .map_err(sql("list sessions"))?;
        let decoded = stmt
            .query_map(args, |row| Ok(decode_session(row)))
            .map_err(sql("list sessions"))?;
        let mut out = Vec::new();
        for row in decoded {
            out.push(
                row.map_err(sql("list sessions"))?
                    .map_err(StoreError::from)?,
            );
        }
        Ok(out)
    }

    // -----------------------------------------------------------------------------
    // Runs.

    /// Stores a run, analysed with `capture`, as its recording's latest, and its
    /// report as the recording's newest revision unless it is that already
    /// ([`revisions`]); returns the revision it is.
    pub fn put_run(
        &self,
        r: &RunRow,
        capture: &crate::align::CaptureConfig,
    ) -> Result<u64, StoreError> {
        rows::check_run(r)?;
        let started = int("started_ns", r.started_ns)?;
        let size = int("file_size", r.file_size)?;
        let mtime = int("file_mtime_ns", r.file_mtime_ns)?;
        let analyzed = int("analyzed_ns", r.analyzed_ns)?;
        let figures = [
            real("ratio", r.ratio)?,
            real("ratio_ci_lo", r.ratio_ci_lo)?,
            real("ratio_ci_hi", r.ratio_ci_hi)?,
            real("stroke_input_um", r.stroke_input_um)?,
            real("stroke_output_um", r.stroke_output_um)?,
            real("sd_x_um", r.sd_x_um)?,
            real("sd_y_um", r.sd_y_um)?,
            real("sd_z_um", r.sd_z_um)?,
            real("natural_frequency_hz", r.natural_frequency_hz)?,
        ];
        let [ratio, lo, hi, s_in, s_out, sd_x, sd_y, sd_z, f_n] = figures;
        let mut conn = self.conn();
        let tx = conn.transaction().map_err(sql("put run"))?;
        tx.execute(
                "INSERT INTO runs (recording, session_id, axis, started_ns, file_size, file_mtime_ns, analyzed_ns, report_json,
                                   ratio, ratio_ci_lo, ratio_ci_hi, stroke_input_um, stroke_output_um,
                                   sd_x_um, sd_y_um, sd_z_um, natural_frequency_hz, warnings, station)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19)
                 ON CONFLICT (recording) DO UPDATE SET
                     session_id = excluded.session_id, axis = excluded.axis, started_ns = excluded.started_ns,
                     file_size = excluded.file_size, file_mtime_ns = excluded.file_mtime_ns,
                     analyzed_ns = excluded.analyzed_ns, report_json = excluded.report_json,
                     ratio = excluded.ratio, ratio_ci_lo = excluded.ratio_ci_lo, ratio_ci_hi = excluded.ratio_ci_hi,
                     stroke_input_um = excluded.stroke_input_um, stroke_output_um = excluded.stroke_output_um,
                     sd_x_um = excluded.sd_x_um, sd_y_um = excluded.sd_y_um, sd_z_um = excluded.sd_z_um,
                     natural_frequency_hz = excluded.natural_frequency_hz, warnings = excluded.warnings,
                     station = excluded.station",
                params![
                    r.recording, r.session_id, r.axis, started, size, mtime, analyzed, r.report_json,
                    ratio, lo, hi, s_in, s_out, sd_x, sd_y, sd_z, f_n, r.warnings, self.station_name()
                ],
            )
            .map_err(sql("put run"))?;
        // A capture config is plain numbers: serialising cannot fail.
        let capture_json = serde_json::to_string(capture).unwrap_or_default();
        let revision =
            revisions::record_in(&tx, &r.recording, analyzed, &r.report_json, &capture_json)?;
        self.queue(&tx, OutboxKind::Run, &r.recording, analyzed)?;
        tx.commit().map_err(sql("put run"))?;
        Ok(revision)
    }

    /// The run of `recording`, if any.
    pub fn get_run(&self, recording: &str) -> Result<Option<RunRow>, StoreError> {
        let conn = self.read();
        let found = conn
            .query_row(
                &format!("SELECT {RUN_COLUMNS} FROM runs WHERE recording = ?1"),
                [recording],
                |row| Ok(decode_run(row)),
            )
            .optional()
            .map_err(sql("get run"))?;
        found.transpose().map_err(StoreError::from)
    }

    /// The runs with `since_ns <= started_ns < until_ns` (each bound optional), oldest
    /// first (ties by recording). A damaged row goes to [`RunList::problems`]; a row
    /// whose `started_ns` itself is damaged is reported whatever the window, since
    /// it cannot be placed in or out of it.
    pub fn list_runs(
        &self,
        since_ns: Option<u64>,
        until_ns: Option<u64>,
    ) -> Result<RunList, StoreError> {
        // No stored start exceeds i64::MAX: a lower bound past it selects nothing, an
        // upper bound past it bounds nothing.
        let since: Option<i64> = i64::try_from(since_ns.unwrap_or(0)).ok();
        let until: Option<i64> = until_ns.and_then(|u| i64::try_from(u).ok());
        let conn = self.read();
        let mut stmt = conn
            .prepare(&format!(
                "SELECT {RUN_COLUMNS} FROM runs
                 WHERE typeof(started_ns) <> 'integer' OR started_ns < 0
                    OR (?1 IS NOT NULL AND started_ns >= ?1 AND (?2 IS NULL OR started_ns < ?2))
                 ORDER BY started_ns, recording"
            ))
            .map_err(sql("list runs"))?;
        let decoded = stmt
            .query_map(params![since, until], |row| Ok(decode_run(row)))
            .map_err(sql("list runs"))?;
        let mut list = RunList::default();
        for row in decoded {
            match row.map_err(sql("list runs"))? {
                Ok(run) => list.rows.push(run),
                Err(problem) => list.problems.push(problem.to_string()),
            }
        }
        Ok(list)
    }
}

/// The connection settings besides the journal mode (which a database in memory
/// does not have).
fn configure(conn: &Connection) -> Result<(), rusqlite::Error> {
    conn.busy_timeout(BUSY_TIMEOUT)?;
    conn.pragma_update(None, "foreign_keys", true)?;
    // Reading a setting touches the file's header: a file that is not an SQLite
    // database fails here, inside `open`, instead of at the first query.
    conn.pragma_query_value(None, "schema_version", |r| r.get::<_, i64>(0))?;
    Ok(())
}

/// (device, inode) of a file, `None` when it is not there.
fn file_identity(path: &Path) -> Option<(u64, u64)> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
    }
    #[cfg(not(unix))]
    {
        std::fs::metadata(path).ok().map(|_| (0, 0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn session(id: &str, created_ns: u64) -> SessionRow {
        SessionRow {
            id: id.into(),
            kind: "program".into(),
            state: "running".into(),
            source_json: r#"{"sim":{}}"#.into(),
            record: true,
            recording: None,
            created_ns,
            updated_ns: created_ns,
            report_json: None,
            error: None,
            operator: None,
            notes: None,
        }
    }

    #[test]
    fn reads_answer_while_a_write_waits_for_another_process_s_lock() {
        let tmp = tempfile::tempdir().unwrap();
        let s = Store::open(tmp.path()).unwrap();
        s.insert_session(&session("a", 1)).unwrap();
        let other = Connection::open(tmp.path().join(DB_FILE)).unwrap();
        other.execute_batch("BEGIN IMMEDIATE").unwrap();
        s.set_busy_timeout(Duration::from_secs(3600));
        let (done_tx, done_rx) = flume::bounded(1);
        std::thread::scope(|scope| {
            let s = &s;
            scope.spawn(move || {
                let r = s.insert_session(&session("b", 2));
                done_tx.send(r.is_ok()).unwrap();
            });
            // The write holds the store's connection, waiting for the lock.
            std::thread::sleep(Duration::from_millis(200));
            let ids: Vec<String> = s
                .list_sessions()
                .unwrap()
                .into_iter()
                .map(|r| r.id)
                .collect();
            assert_eq!(ids, ["a"]);
            assert!(s.get_session("a").unwrap().is_some());
            assert!(s.audit().unwrap().is_empty());
            assert!(matches!(
                s.health(),
                Ok(()) | Err(StoreError::Waiting { .. })
            ));
            assert!(
                done_rx.is_empty(),
                "the reads answered while the write waited"
            );
            // Past a second, health says the write waits.
            std::thread::sleep(Duration::from_millis(1200));
            let e = s.health().unwrap_err();
            assert!(e.to_string().starts_with("a write has waited"), "{e}");
            other.execute_batch("ROLLBACK").unwrap();
            assert!(done_rx.recv().unwrap());
        });
        assert_eq!(s.list_sessions().unwrap().len(), 2);
        s.health().unwrap();
    }

    #[test]
    fn a_new_data_directory_is_its_owners_only_and_its_store_0600() {
        use std::os::unix::fs::PermissionsExt;
        let tmp = tempfile::tempdir().unwrap();
        let data = tmp.path().join("new/var");
        Store::open(&data).unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        for d in [tmp.path().join("new"), data.clone()] {
            assert_eq!(mode(&d) & 0o077, 0, "{} is {:o}", d.display(), mode(&d));
        }
        assert_eq!(mode(&data.join(DB_FILE)), 0o600);
    }

    #[test]
    fn store_is_send_and_sync() {
        fn check<T: Send + Sync>() {}
        check::<Store>();
    }

    #[test]
    fn in_memory_store_has_the_schema_and_no_path() {
        let store = Store::open_in_memory().unwrap();
        assert_eq!(store.path(), None);
        assert_eq!(
            store.schema_version().unwrap(),
            migrations::SUPPORTED_VERSION
        );
        assert!(store.list_sessions().unwrap().is_empty());
        assert_eq!(store.list_runs(None, None).unwrap(), RunList::default());
    }

    #[test]
    fn invalid_values_are_refused_before_sql() {
        let store = Store::open_in_memory().unwrap();
        let mut s = session("a", 1);
        s.state = "paused".into();
        assert!(matches!(
            store.insert_session(&s),
            Err(StoreError::Invalid {
                column: "state",
                ..
            })
        ));
        let mut s = session("a", 1);
        s.kind = "batch".into();
        assert!(matches!(
            store.insert_session(&s),
            Err(StoreError::Invalid { column: "kind", .. })
        ));
        let mut s = session("a", u64::MAX);
        s.updated_ns = 1;
        assert!(matches!(
            store.insert_session(&s),
            Err(StoreError::Invalid {
                column: "created_ns",
                ..
            })
        ));
        let mut s = session("a", 1);
        s.source_json = "{".into();
        assert!(matches!(
            store.insert_session(&s),
            Err(StoreError::Invalid {
                column: "source_json",
                ..
            })
        ));
        assert!(
            store.list_sessions().unwrap().is_empty(),
            "nothing was written"
        );
    }

    #[test]
    fn update_keeps_columns_given_as_none() {
        let store = Store::open_in_memory().unwrap();
        store.insert_session(&session("a", 1)).unwrap();
        let update = |state: &str, recording: Option<&str>, error: Option<&str>| SessionUpdate {
            id: "a".into(),
            state: state.into(),
            updated_ns: 5,
            recording: recording.map(str::to_string),
            report_json: None,
            error: error.map(str::to_string),
        };
        store
            .update_session(&update("running", Some("a.mcap"), None))
            .unwrap();
        store
            .update_session(&update("failed", None, Some("device gone")))
            .unwrap();
        let got = store.get_session("a").unwrap().unwrap();
        assert_eq!(got.state, "failed");
        assert_eq!(got.recording.as_deref(), Some("a.mcap"));
        assert_eq!(got.error.as_deref(), Some("device gone"));
        assert_eq!(got.report_json, None);
        assert_eq!(got.updated_ns, 5);
    }

    #[test]
    fn window_bounds_past_i64_are_handled() {
        let store = Store::open_in_memory().unwrap();
        let last = i64::MAX as u64;
        store
            .put_run(
                &RunRow {
                    recording: "late.mcap".into(),
                    session_id: None,
                    axis: "x".into(),
                    started_ns: last,
                    file_size: 0,
                    file_mtime_ns: 0,
                    analyzed_ns: 0,
                    report_json: "{}".into(),
                    ratio: None,
                    ratio_ci_lo: None,
                    ratio_ci_hi: None,
                    stroke_input_um: None,
                    stroke_output_um: None,
                    sd_x_um: None,
                    sd_y_um: None,
                    sd_z_um: None,
                    natural_frequency_hz: None,
                    warnings: 0,
                },
                &crate::align::CaptureConfig::default(),
            )
            .unwrap();
        // A lower bound past i64::MAX selects nothing (not the row at i64::MAX).
        assert!(store
            .list_runs(Some(last + 1), None)
            .unwrap()
            .rows
            .is_empty());
        assert_eq!(store.list_runs(Some(last), None).unwrap().rows.len(), 1);
        // An upper bound past i64::MAX bounds nothing; at i64::MAX it is exclusive.
        assert_eq!(store.list_runs(None, Some(u64::MAX)).unwrap().rows.len(), 1);
        assert!(store.list_runs(None, Some(last)).unwrap().rows.is_empty());
    }
}
