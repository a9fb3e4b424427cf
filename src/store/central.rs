//! The central store: PostgreSQL, shared by many stations (`[store] url =
//! "postgres://…"`), through the maintained `postgres` client (no protocol of our own).
//!
//! Owns: the central schema (versioned in `stagecal_schema`; a database newer than the
//! code is refused, never downgraded; concurrent migrations are serialised by a
//! transaction-scoped advisory lock) and the idempotent writes the forwarder makes.
//! Every key starts with the station: `stagecal_sessions (station, id)` and
//! `stagecal_runs (station, recording, revision)`. A session keeps the copy of the
//! highest revision (its count of writes), so a copy sent twice or late changes
//! nothing; each analysis of a recording is a revision of its own (its `analyzed_ns`),
//! and the older ones stay.
//!
//! Synchronous, like the station's own store: the client runs its own small runtime,
//! so it is called from a thread of its own (the forwarder's) or from
//! `spawn_blocking`, never from a task.

use super::outbox::ForwardedSession;
use super::station::redact;
use super::station::TlsMode;
use super::RunRow;
use postgres::{Client, NoTls};
use std::time::Duration;

/// The key of the advisory lock that serialises migrations (any constant no other
/// program on the database uses: "stagecal" in ASCII).
const MIGRATION_LOCK: i64 = 0x7374_6167_6563_616c;

/// How long a connection attempt may take before the store counts as unreachable.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// Migration 1: sessions and runs, keyed by station.
const V1: &str = "
CREATE TABLE stagecal_sessions (
    station     TEXT    NOT NULL,
    id          TEXT    NOT NULL,
    revision    BIGINT  NOT NULL,
    kind        TEXT    NOT NULL,
    state       TEXT    NOT NULL,
    source_json TEXT    NOT NULL,
    record      BOOLEAN NOT NULL,
    recording   TEXT,
    created_ns  BIGINT  NOT NULL,
    updated_ns  BIGINT  NOT NULL,
    report_json TEXT,
    error       TEXT,
    operator    TEXT,
    notes       TEXT,
    PRIMARY KEY (station, id)
);
CREATE INDEX stagecal_sessions_by_created ON stagecal_sessions (station, created_ns);

CREATE TABLE stagecal_runs (
    station              TEXT    NOT NULL,
    recording            TEXT    NOT NULL,
    revision             BIGINT  NOT NULL,
    session_id           TEXT,
    axis                 TEXT    NOT NULL,
    started_ns           BIGINT  NOT NULL,
    file_size            BIGINT  NOT NULL,
    file_mtime_ns        BIGINT  NOT NULL,
    analyzed_ns          BIGINT  NOT NULL,
    report_json          TEXT    NOT NULL,
    ratio                DOUBLE PRECISION,
    ratio_ci_lo          DOUBLE PRECISION,
    ratio_ci_hi          DOUBLE PRECISION,
    stroke_input_um      DOUBLE PRECISION,
    stroke_output_um     DOUBLE PRECISION,
    sd_x_um              DOUBLE PRECISION,
    sd_y_um              DOUBLE PRECISION,
    sd_z_um              DOUBLE PRECISION,
    natural_frequency_hz DOUBLE PRECISION,
    warnings             INTEGER NOT NULL,
    PRIMARY KEY (station, recording, revision)
);
CREATE INDEX stagecal_runs_by_started ON stagecal_runs (station, started_ns);
";

/// Migration 2: re-analysis of the archive. A run written by `stagecal reanalyze`
/// names its analysis version (the code's version and its capture settings); one
/// recording has at most one run of each version, so a shard run again after it was
/// killed writes only what is missing. A station's own forwarded runs name none.
const V2: &str = "
ALTER TABLE stagecal_runs ADD COLUMN analysis_version TEXT;
CREATE UNIQUE INDEX stagecal_runs_by_version ON stagecal_runs (station, recording, analysis_version)
    WHERE analysis_version IS NOT NULL;
";

/// Migration 3: which data directory forwards under each station id. Two daemons given
/// one id (a copied configuration, two cloned machines with one host name) would
/// overwrite each other's rows of a colliding session id; the second to claim the id is
/// refused instead, its rows kept in its outbox.
const V3: &str = "
CREATE TABLE stagecal_stations (
    station    TEXT NOT NULL PRIMARY KEY,
    instance   TEXT NOT NULL
);
";

/// The central migrations in order; the central schema version of this code is their
/// number. A released entry is never changed: a change is a new entry at the end.
pub const MIGRATIONS: &[&str] = &[V1, V2, V3];

/// The central schema version this code reads and writes.
pub const SUPPORTED_VERSION: i32 = MIGRATIONS.len() as i32;

/// An error of the central store. It never shows a password.
#[derive(Debug, thiserror::Error)]
pub enum CentralError {
    /// The URL does not parse as libpq's URL form.
    #[error("store.url {url}: {source}")]
    Url {
        /// The URL, its password masked.
        url: String,
        /// Why.
        #[source]
        source: postgres::Error,
    },
    /// TLS cannot be set up as asked (`sslmode`, `sslrootcert`).
    #[error("central store {url}: TLS: {why}")]
    Tls {
        /// The URL, its password masked.
        url: String,
        /// What is wrong.
        why: String,
    },
    /// The server cannot be reached or refused the connection (down, network cut,
    /// credentials rejected, its certificate not trusted).
    #[error("cannot connect to the central store {url}")]
    Connect {
        /// The URL, its password masked.
        url: String,
        /// Why.
        #[source]
        source: postgres::Error,
    },
    /// A statement failed (the connection may have been lost on the way).
    #[error("central store: {op} failed")]
    Query {
        /// What the store was doing.
        op: &'static str,
        /// Why.
        #[source]
        source: postgres::Error,
    },
    /// The database was migrated by a newer stagecal.
    #[error("the central store has schema version {found}, newer than the {supported} this stagecal supports; upgrade stagecal")]
    TooNew {
        /// The database's version.
        found: i32,
        /// The newest version this code knows.
        supported: i32,
    },
    /// Another data directory forwards under this station id.
    #[error("station id {station:?} is claimed in the central store by another data directory (instance {holder}); this one ({mine}) forwards nothing until it has an id of its own ([station] id), or, if the other is retired for good, its claim is removed: DELETE FROM stagecal_stations WHERE station = '{station}'")]
    StationTaken {
        /// The station id.
        station: String,
        /// The instance that holds it.
        holder: String,
        /// This data directory's instance.
        mine: String,
    },
    /// The server accepted the connection and did not answer within the limit.
    #[error("cannot connect to the central store {url}: no answer within {secs:.0} s")]
    NoAnswer {
        /// The URL, its password masked.
        url: String,
        /// The limit, s.
        secs: f64,
    },
    /// The database holds no central store (`stagecal_schema` is missing or empty):
    /// a reader does not create one.
    #[error("{url} holds no stagecal central store (no stagecal_schema table): check the database name; a station's daemon creates it")]
    NotCentral {
        /// The URL, its password masked.
        url: String,
    },
    /// A value does not fit its column (a time or size past `i64::MAX`).
    #[error("central store: {what} {value} does not fit a BIGINT")]
    Range {
        /// The field.
        what: &'static str,
        /// The value.
        value: u64,
    },
}

fn query(op: &'static str) -> impl FnOnce(postgres::Error) -> CentralError {
    move |source| CentralError::Query { op, source }
}

fn big(what: &'static str, value: u64) -> Result<i64, CentralError> {
    i64::try_from(value).map_err(|_| CentralError::Range { what, value })
}

/// One row for the central store, with the station it belongs to.
#[derive(Debug, Clone, PartialEq)]
pub enum Forwarded {
    /// A session.
    Session {
        /// Its station.
        station: String,
        /// The row and its revision.
        session: ForwardedSession,
    },
    /// An analyzed recording.
    Run {
        /// Its station.
        station: String,
        /// The row (its revision is its `analyzed_ns`).
        run: RunRow,
    },
}

/// A session as the central store holds it (what the fleet and the tests read).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CentralSession {
    /// Its station.
    pub station: String,
    /// Its id at that station.
    pub id: String,
    /// Its revision.
    pub revision: i64,
    /// Its state.
    pub state: String,
    /// Its recording, once there is one.
    pub recording: Option<String>,
}

/// A run as the central store holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct CentralRun {
    /// Its station.
    pub station: String,
    /// The recording.
    pub recording: String,
    /// The analysis's revision (its `analyzed_ns`).
    pub revision: i64,
    /// The axis under test.
    pub axis: String,
    /// The reduction ratio.
    pub ratio: Option<f64>,
}

/// The TLS client of a connection: rustls (its ring provider), the server's chain
/// checked against the certificates in `root` (PEM), or else the system's roots, and
/// its name against the host.
fn tls_connector(
    root: Option<&std::path::Path>,
    shown: &str,
) -> Result<tokio_postgres_rustls::MakeRustlsConnect, CentralError> {
    use rustls::pki_types::{pem::PemObject, CertificateDer};
    let bad = |why: String| CentralError::Tls {
        url: shown.to_string(),
        why,
    };
    let mut roots = rustls::RootCertStore::empty();
    match root {
        Some(p) => {
            let certs = CertificateDer::pem_file_iter(p)
                .map_err(|e| bad(format!("sslrootcert {}: {e}", p.display())))?;
            for c in certs {
                let c = c.map_err(|e| bad(format!("sslrootcert {}: {e}", p.display())))?;
                roots
                    .add(c)
                    .map_err(|e| bad(format!("sslrootcert {}: {e}", p.display())))?;
            }
            if roots.is_empty() {
                return Err(bad(format!(
                    "sslrootcert {}: no certificate in it",
                    p.display()
                )));
            }
        }
        None => {
            for c in rustls_native_certs::load_native_certs().certs {
                // A system root rustls cannot parse is one fewer root, not a failure.
                let _ = roots.add(c);
            }
        }
    }
    // ring: the provider object_store's client builds already. aws-lc-rs (the one
    // rustls now prefers, for its post-quantum key exchange) is a C and cmake build of
    // minutes on a lab PC, for a connection inside the lab's network.
    #[allow(deprecated)]
    let provider = rustls::crypto::ring::default_provider();
    let config = rustls::ClientConfig::builder_with_provider(std::sync::Arc::new(provider))
        .with_safe_default_protocol_versions()
        .map_err(|e| bad(e.to_string()))?
        .with_root_certificates(roots)
        .with_no_client_auth();
    Ok(tokio_postgres_rustls::MakeRustlsConnect::new(config))
}

/// A connection to the central store, its schema migrated.
pub struct Central {
    client: Client,
}

impl Central {
    /// Connects to `url` (libpq's URL form; the password from the URL or else
    /// `PGPASSWORD`, as libpq users expect) within [`CONNECT_TIMEOUT`] and brings the
    /// schema to [`SUPPORTED_VERSION`].
    pub fn connect(url: &str) -> Result<Central, CentralError> {
        let mut central = Central::open(url)?;
        central.migrate()?;
        Ok(central)
    }

    /// Connects to `url` to read only: nothing is created or migrated. A database
    /// without the central schema, or with a newer one, is refused.
    pub fn connect_read(url: &str) -> Result<Central, CentralError> {
        let mut central = Central::open(url)?;
        let found: Option<i32> = central
            .client
            .query_opt(
                "SELECT version FROM stagecal_schema WHERE to_regclass('stagecal_schema') IS NOT NULL",
                &[],
            )
            .map_err(|_| CentralError::NotCentral { url: redact(url) })?
            .map(|r| r.get(0));
        match found {
            None | Some(0) => Err(CentralError::NotCentral { url: redact(url) }),
            Some(v) if v > SUPPORTED_VERSION => Err(CentralError::TooNew {
                found: v,
                supported: SUPPORTED_VERSION,
            }),
            Some(_) => Ok(central),
        }
    }

    /// `connect` (or `connect_read`, `read`) on a thread of its own, given up after
    /// `limit` without an answer: for the commands that must not wait for ever on a
    /// server that accepts and then says nothing (the thread is left to the process's
    /// end).
    pub fn connect_within(url: &str, limit: Duration, read: bool) -> Result<Central, CentralError> {
        let (tx, rx) = flume::bounded(1);
        let u = url.to_string();
        std::thread::Builder::new()
            .name("stagecal-connect".into())
            .spawn(move || {
                let _ = tx.send(if read {
                    Central::connect_read(&u)
                } else {
                    Central::connect(&u)
                });
            })
            .map_err(|_| CentralError::NoAnswer {
                url: redact(url),
                secs: 0.0,
            })?;
        rx.recv_timeout(limit).unwrap_or_else(|_| {
            Err(CentralError::NoAnswer {
                url: redact(url),
                secs: limit.as_secs_f64(),
            })
        })
    }

    /// A connection to `url`, its schema as it is: TLS as `sslmode` (or `PGSSLMODE`)
    /// says, default `prefer`; the server's certificate checked against `sslrootcert`
    /// (or `PGSSLROOTCERT`), else the system's roots.
    fn open(url: &str) -> Result<Central, CentralError> {
        let shown = redact(url);
        let pg = super::station::PgUrl::parse(url).map_err(|e| CentralError::Tls {
            url: shown.clone(),
            why: e.to_string(),
        })?;
        let env = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
        let tls = match pg.tls {
            Some(t) => t,
            None => match env("PGSSLMODE") {
                Some(v) => TlsMode::parse(&v).ok_or_else(|| CentralError::Tls {
                    url: shown.clone(),
                    why: format!("PGSSLMODE {v:?} is not one of disable, allow, prefer, require, verify-ca, verify-full"),
                })?,
                None => TlsMode::Prefer,
            },
        };
        let root = pg
            .root_cert
            .clone()
            .or_else(|| env("PGSSLROOTCERT").map(std::path::PathBuf::from));
        let mut config: postgres::Config = pg.url.parse().map_err(|source| CentralError::Url {
            url: shown.clone(),
            source,
        })?;
        config.ssl_mode(match tls {
            TlsMode::Disable => postgres::config::SslMode::Disable,
            TlsMode::Prefer => postgres::config::SslMode::Prefer,
            TlsMode::Require => postgres::config::SslMode::Require,
        });
        if config.get_password().is_none() {
            if let Some(pw) = std::env::var_os("PGPASSWORD") {
                config.password(pw.as_encoded_bytes());
            }
        }
        if config.get_connect_timeout().is_none() {
            config.connect_timeout(CONNECT_TIMEOUT);
        }
        if config.get_application_name().is_none() {
            config.application_name("stagecal");
        }
        // A statement that waits (for a lock another client holds) ends with an error
        // the forwarder retries, rather than holding the outbox for ever.
        if config.get_options().is_none() {
            config.options("-c statement_timeout=30000");
        }
        let client = match tls {
            TlsMode::Disable => config.connect(NoTls),
            _ => config.connect(tls_connector(root.as_deref(), &shown)?),
        }
        .map_err(|source| CentralError::Connect { url: shown, source })?;
        Ok(Central { client })
    }

    /// Whether this connection is encrypted (the server's own account, `pg_stat_ssl`).
    pub fn encrypted(&mut self) -> Result<bool, CentralError> {
        self.client
            .query_one(
                "SELECT ssl FROM pg_stat_ssl WHERE pid = pg_backend_pid()",
                &[],
            )
            .map(|r| r.get(0))
            .map_err(|source| CentralError::Query {
                op: "read the connection's TLS state",
                source,
            })
    }

    /// Applies the missing migrations in one transaction under the advisory lock (a
    /// second daemon migrating at the same time waits, then finds nothing to do) and
    /// returns the version.
    pub fn migrate(&mut self) -> Result<i32, CentralError> {
        migrate_with(&mut self.client, MIGRATIONS)
    }

    /// Writes `batch` in one transaction, in its order: all of it or nothing. The
    /// schema's version is read inside it: a database migrated by a newer stagecal since
    /// the connection was made is refused, not written.
    pub fn apply(&mut self, batch: &[Forwarded]) -> Result<(), CentralError> {
        let mut tx = self.client.transaction().map_err(query("begin"))?;
        let found: i32 = tx
            .query_one("SELECT version FROM stagecal_schema", &[])
            .map_err(query("read the schema version"))?
            .get(0);
        if found > SUPPORTED_VERSION {
            return Err(CentralError::TooNew {
                found,
                supported: SUPPORTED_VERSION,
            });
        }
        for f in batch {
            match f {
                Forwarded::Session { station, session } => put_session(&mut tx, station, session)?,
                Forwarded::Run { station, run } => {
                    put_run(&mut tx, station, run, None)?;
                }
            }
        }
        tx.commit().map_err(query("commit"))
    }

    /// Every session, by station and id.
    pub fn sessions(&mut self) -> Result<Vec<CentralSession>, CentralError> {
        let rows = self
            .client
            .query(
                "SELECT station, id, revision, state, recording FROM stagecal_sessions ORDER BY station, id",
                &[],
            )
            .map_err(query("list sessions"))?;
        Ok(rows
            .iter()
            .map(|r| CentralSession {
                station: r.get(0),
                id: r.get(1),
                revision: r.get(2),
                state: r.get(3),
                recording: r.get(4),
            })
            .collect())
    }

    /// One recording's revisions, oldest first: (revision, its report JSON).
    pub fn revisions(
        &mut self,
        station: &str,
        recording: &str,
    ) -> Result<Vec<(i64, String)>, CentralError> {
        let rows = self
            .client
            .query(
                "SELECT revision, report_json FROM stagecal_runs
                 WHERE station = $1 AND recording = $2 ORDER BY revision",
                &[&station, &recording],
            )
            .map_err(query("list a recording's revisions"))?;
        Ok(rows.iter().map(|r| (r.get(0), r.get(1))).collect())
    }

    /// Every run revision, by station, recording and revision.
    pub fn runs(&mut self) -> Result<Vec<CentralRun>, CentralError> {
        let rows = self
            .client
            .query(
                "SELECT station, recording, revision, axis, ratio FROM stagecal_runs ORDER BY station, recording, revision",
                &[],
            )
            .map_err(query("list runs"))?;
        Ok(rows
            .iter()
            .map(|r| CentralRun {
                station: r.get(0),
                recording: r.get(1),
                revision: r.get(2),
                axis: r.get(3),
                ratio: r.get(4),
            })
            .collect())
    }

    /// The latest revision of every recording whose run started at or after
    /// `since_ns` (all with `None`), by station and start, each row (station,
    /// recording, revision, started_ns, report JSON) handed to `each` as it arrives, so
    /// that a caller keeping less than the report JSON (the fleet view) holds one row's
    /// JSON at a time, not every run's.
    pub fn each_latest_run(
        &mut self,
        since_ns: Option<u64>,
        each: &mut dyn FnMut(String, String, i64, u64, &str),
    ) -> Result<(), CentralError> {
        use postgres::fallible_iterator::FallibleIterator;
        let since = big("since", since_ns.unwrap_or(0))?;
        let mut rows = self
            .client
            .query_raw(
                "SELECT station, recording, revision, started_ns, report_json FROM (
                     SELECT DISTINCT ON (station, recording) station, recording, revision, started_ns, report_json
                     FROM stagecal_runs WHERE started_ns >= $1
                     ORDER BY station, recording, revision DESC) latest
                 ORDER BY station, started_ns, recording",
                [&since],
            )
            .map_err(query("list the latest runs"))?;
        while let Some(r) = rows.next().map_err(query("list the latest runs"))? {
            let started: i64 = r.get(3);
            let json: &str = r.get(4);
            each(
                r.get(0),
                r.get(1),
                r.get(2),
                u64::try_from(started).unwrap_or(0),
                json,
            );
        }
        Ok(())
    }

    /// Claims `station` for the data directory `instance` (first come), or says which
    /// other data directory holds it.
    pub fn claim(&mut self, station: &str, instance: &str) -> Result<(), CentralError> {
        self.client
            .execute(
                "INSERT INTO stagecal_stations (station, instance) VALUES ($1, $2) ON CONFLICT (station) DO NOTHING",
                &[&station, &instance],
            )
            .map_err(query("claim the station id"))?;
        let holder: String = self
            .client
            .query_one(
                "SELECT instance FROM stagecal_stations WHERE station = $1",
                &[&station],
            )
            .map_err(query("claim the station id"))?
            .get(0);
        if holder == instance {
            Ok(())
        } else {
            Err(CentralError::StationTaken {
                station: station.to_string(),
                holder,
                mine: instance.to_string(),
            })
        }
    }

    /// Whether `station`'s `recording` has a run of analysis `version` already.
    pub fn has_analysis(
        &mut self,
        station: &str,
        recording: &str,
        version: &str,
    ) -> Result<bool, CentralError> {
        let row = self
            .client
            .query_opt(
                "SELECT 1 FROM stagecal_runs WHERE station = $1 AND recording = $2 AND analysis_version = $3",
                &[&station, &recording, &version],
            )
            .map_err(query("look up an analysis"))?;
        Ok(row.is_some())
    }

    /// Writes a run of analysis `version` (a revision of its own, `run.analyzed_ns`);
    /// `false` when the recording has one of that version already (another shard's
    /// attempt got there first), which is left as it is.
    pub fn put_analysis(
        &mut self,
        station: &str,
        run: &RunRow,
        version: &str,
    ) -> Result<bool, CentralError> {
        let mut tx = self.client.transaction().map_err(query("begin"))?;
        let n = put_run(&mut tx, station, run, Some(version))?;
        tx.commit().map_err(query("commit"))?;
        Ok(n == 1)
    }

    /// The stations with a session or a run in the store, in name order.
    pub fn stations_with_rows(&mut self) -> Result<Vec<String>, CentralError> {
        let rows = self
            .client
            .query(
                "SELECT station FROM stagecal_sessions UNION SELECT station FROM stagecal_runs ORDER BY 1",
                &[],
            )
            .map_err(query("list the stations"))?;
        Ok(rows.iter().map(|r| r.get(0)).collect())
    }

    /// Removes every session, run and claim of `stations` (the benches' own rows) in
    /// one transaction; returns the rows removed.
    pub fn remove_stations(&mut self, stations: &[String]) -> Result<u64, CentralError> {
        let mut tx = self
            .client
            .transaction()
            .map_err(query("begin removing stations"))?;
        let mut n = 0;
        for table in ["stagecal_sessions", "stagecal_runs", "stagecal_stations"] {
            n += tx
                .execute(
                    &format!("DELETE FROM {table} WHERE station = ANY($1)"),
                    &[&stations],
                )
                .map_err(query("remove stations"))?;
        }
        tx.commit().map_err(query("commit removing stations"))?;
        Ok(n)
    }

    /// Whether the connection still answers (within [`CONNECT_TIMEOUT`]).
    pub fn ping(&mut self) -> Result<(), CentralError> {
        self.client
            .is_valid(CONNECT_TIMEOUT)
            .map_err(query("check the connection"))
    }

    /// The central schema version.
    pub fn schema_version(&mut self) -> Result<i32, CentralError> {
        let row = self
            .client
            .query_one("SELECT version FROM stagecal_schema", &[])
            .map_err(query("read the schema version"))?;
        Ok(row.get(0))
    }
}

/// [`Central::migrate`] with an explicit list (tests use a longer one).
pub fn migrate_with(client: &mut Client, migrations: &[&str]) -> Result<i32, CentralError> {
    let supported = i32::try_from(migrations.len()).unwrap_or(i32::MAX);
    let mut tx = client.transaction().map_err(query("begin migration"))?;
    tx.execute("SELECT pg_advisory_xact_lock($1)", &[&MIGRATION_LOCK])
        .map_err(query("take the migration lock"))?;
    tx.batch_execute("CREATE TABLE IF NOT EXISTS stagecal_schema (version INTEGER NOT NULL)")
        .map_err(query("create the schema table"))?;
    let found: Option<i32> = tx
        .query_opt("SELECT version FROM stagecal_schema", &[])
        .map_err(query("read the schema version"))?
        .map(|r| r.get(0));
    let version = match found {
        Some(v) => v,
        None => {
            tx.execute("INSERT INTO stagecal_schema (version) VALUES (0)", &[])
                .map_err(query("set the schema version"))?;
            0
        }
    };
    if version > supported {
        return Err(CentralError::TooNew {
            found: version,
            supported,
        });
    }
    for sql in &migrations[usize::try_from(version).unwrap_or(0)..] {
        tx.batch_execute(sql).map_err(query("apply a migration"))?;
    }
    tx.execute("UPDATE stagecal_schema SET version = $1", &[&supported])
        .map_err(query("set the schema version"))?;
    tx.commit().map_err(query("commit the migration"))?;
    Ok(supported)
}

fn put_session(
    tx: &mut postgres::Transaction<'_>,
    station: &str,
    f: &ForwardedSession,
) -> Result<(), CentralError> {
    let s = &f.row;
    let created = big("created_ns", s.created_ns)?;
    let updated = big("updated_ns", s.updated_ns)?;
    tx.execute(
        "INSERT INTO stagecal_sessions (station, id, revision, kind, state, source_json, record, recording,
                                        created_ns, updated_ns, report_json, error, operator, notes)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14)
         ON CONFLICT (station, id) DO UPDATE SET
             revision = EXCLUDED.revision, kind = EXCLUDED.kind, state = EXCLUDED.state,
             source_json = EXCLUDED.source_json, record = EXCLUDED.record, recording = EXCLUDED.recording,
             created_ns = EXCLUDED.created_ns, updated_ns = EXCLUDED.updated_ns,
             report_json = EXCLUDED.report_json, error = EXCLUDED.error,
             operator = EXCLUDED.operator, notes = EXCLUDED.notes
         WHERE stagecal_sessions.revision < EXCLUDED.revision",
        &[
            &station, &s.id, &f.revision, &s.kind, &s.state, &s.source_json, &s.record, &s.recording,
            &created, &updated, &s.report_json, &s.error, &s.operator, &s.notes,
        ],
    )
    .map_err(query("put a session"))?;
    Ok(())
}

/// Writes one run; the number of rows written (0: that revision, or that analysis
/// version, is there already).
fn put_run(
    tx: &mut postgres::Transaction<'_>,
    station: &str,
    r: &RunRow,
    version: Option<&str>,
) -> Result<u64, CentralError> {
    let analyzed = big("analyzed_ns", r.analyzed_ns)?;
    let started = big("started_ns", r.started_ns)?;
    let size = big("file_size", r.file_size)?;
    let mtime = big("file_mtime_ns", r.file_mtime_ns)?;
    let warnings = i32::try_from(r.warnings).unwrap_or(i32::MAX);
    tx.execute(
        "INSERT INTO stagecal_runs (station, recording, revision, session_id, axis, started_ns, file_size,
                                    file_mtime_ns, analyzed_ns, report_json, ratio, ratio_ci_lo, ratio_ci_hi,
                                    stroke_input_um, stroke_output_um, sd_x_um, sd_y_um, sd_z_um,
                                    natural_frequency_hz, warnings, analysis_version)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17, $18, $19, $20, $21)
         ON CONFLICT DO NOTHING",
        &[
            &station, &r.recording, &analyzed, &r.session_id, &r.axis, &started, &size, &mtime, &analyzed,
            &r.report_json, &r.ratio, &r.ratio_ci_lo, &r.ratio_ci_hi, &r.stroke_input_um,
            &r.stroke_output_um, &r.sd_x_um, &r.sd_y_um, &r.sd_z_um, &r.natural_frequency_hz, &warnings,
            &version,
        ],
    )
    .map_err(query("put a run"))
}
