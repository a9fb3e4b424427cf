//! Which station a row comes from (`[station]`) and where a station's results go
//! (`[store]`): the station's own SQLite database always, and a central store shared
//! by many stations when `url` names one.
//!
//! A station id is the part of every central key that tells two stations apart: two
//! stations whose session ids collide (the same second and program) never overwrite
//! each other's rows, because the central key is the station and the id.

use serde::{Deserialize, Serialize};

/// The longest station id, characters.
pub const STATION_ID_MAX: usize = 64;

/// A station's id: 1 to [`STATION_ID_MAX`] characters of `A-Z a-z 0-9 . _ -`, so that
/// it is one path segment of an archive key and one label value of a metric as it is.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(transparent)]
pub struct StationId(String);

/// Why a station id or a store URL cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StationError {
    /// The id has a character outside the set, or is empty or too long.
    #[error("station id {id:?} must be 1 to 64 characters of A-Z, a-z, 0-9, '.', '_' and '-'")]
    BadId {
        /// The id as given.
        id: String,
    },
    /// No id is configured and the host name is not a valid id.
    #[error("the host name {host:?} is not a valid station id (1 to 64 characters of A-Z, a-z, 0-9, '.', '_' and '-'): set [station] id")]
    BadHostName {
        /// The host name.
        host: String,
    },
    /// A `postgres://` URL the client cannot use (no host, a port out of range, an
    /// option it does not know).
    #[error("store.url {url:?} cannot be used: {why}")]
    BadPostgresUrl {
        /// The URL, its password masked.
        url: String,
        /// Why.
        why: String,
    },
    /// The store URL names no store this build knows.
    #[error("store.url {url:?} is neither `sqlite:` (the station's own database, the default) nor `postgres://USER@HOST[:PORT]/DB` (a central PostgreSQL store)")]
    BadUrl {
        /// The URL as given.
        url: String,
    },
}

impl StationId {
    /// `id` when it is a valid station id.
    pub fn new(id: &str) -> Result<StationId, StationError> {
        let ok = !id.is_empty()
            && id.len() <= STATION_ID_MAX
            && id
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'));
        if ok {
            Ok(StationId(id.to_string()))
        } else {
            Err(StationError::BadId { id: id.to_string() })
        }
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for StationId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// `[station]`: this station's identity.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StationConfig {
    /// The station's id; unset: the host name.
    pub id: Option<String>,
}

impl StationConfig {
    /// The configured id, checked; unset: the host name, which must be a valid id too.
    pub fn resolve(&self) -> Result<StationId, StationError> {
        match &self.id {
            Some(id) => StationId::new(id),
            None => {
                let host = host_name();
                StationId::new(&host).map_err(|_| StationError::BadHostName { host })
            }
        }
    }

    /// Checks a configured id (the host name is checked when it is used).
    pub fn validate(&self) -> Result<(), StationError> {
        match &self.id {
            Some(id) => StationId::new(id).map(|_| ()),
            None => Ok(()),
        }
    }
}

/// `[store]`: where the station's results go besides its own database.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StoreConfig {
    /// Unset or `sqlite:`: the station's own database only. `postgres://…`: a central
    /// PostgreSQL store, fed through the station's outbox (store-and-forward).
    pub url: Option<String>,
}

/// Where a station's results go, from `store.url`.
#[derive(Clone, PartialEq, Eq)]
pub enum StoreTarget {
    /// The station's own SQLite database only.
    Local,
    /// A central PostgreSQL store (libpq's URL form; the password from the URL or
    /// `PGPASSWORD`), fed through the outbox.
    Postgres(String),
}

impl std::fmt::Debug for StoreTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StoreTarget::Local => f.write_str("Local"),
            // Never the password a URL may hold.
            StoreTarget::Postgres(url) => write!(f, "Postgres({})", redact(url)),
        }
    }
}

impl StoreConfig {
    /// The target `url` names.
    pub fn target(&self) -> Result<StoreTarget, StationError> {
        match self.url.as_deref() {
            None | Some("sqlite:") => Ok(StoreTarget::Local),
            Some(u) => {
                // A scheme is case-insensitive (RFC 3986); the client reads it in
                // lower case.
                let (scheme, rest) = u.split_once("://").unwrap_or((u, ""));
                let scheme = scheme.to_ascii_lowercase();
                if scheme != "postgres" && scheme != "postgresql" {
                    return Err(StationError::BadUrl { url: redact(u) });
                }
                let url = format!("{scheme}://{rest}");
                let bad = |why: String| StationError::BadPostgresUrl {
                    url: redact(u),
                    why,
                };
                let pg = PgUrl::parse(&url).map_err(|e| bad(e.to_string()))?;
                let config = pg
                    .url
                    .parse::<postgres::Config>()
                    .map_err(|e| bad(e.to_string()))?;
                if config.get_hosts().is_empty() {
                    return Err(bad("it names no host".into()));
                }
                Ok(StoreTarget::Postgres(url))
            }
        }
    }
}

/// Whether and how a connection to PostgreSQL uses TLS (libpq's `sslmode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TlsMode {
    /// `disable`: never.
    Disable,
    /// `allow`, `prefer` (the default): TLS when the server offers it, else plain.
    Prefer,
    /// `require`, `verify-ca`, `verify-full`: TLS or no connection.
    Require,
}

/// What is wrong with a URL's TLS settings.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PgUrlError {
    /// `sslmode` has another value.
    #[error(
        "sslmode {value:?} is not one of disable, allow, prefer, require, verify-ca, verify-full"
    )]
    SslMode {
        /// The value.
        value: String,
    },
    /// `sslrootcert=` with no file.
    #[error("sslrootcert names no file")]
    NoRootCert,
}

/// A `postgres://` URL as the client takes it, with what libpq reads that the client
/// does not: `sslmode`'s `allow`, `verify-ca` and `verify-full`, and `sslrootcert`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PgUrl {
    /// The URL without `sslrootcert`, its `sslmode` one the client knows.
    pub url: String,
    /// `sslmode` (`None`: not in the URL; `PGSSLMODE`, else `prefer`).
    pub tls: Option<TlsMode>,
    /// `sslrootcert`: the file of the certificates a server's is checked against
    /// (`None`: not in the URL; `PGSSLROOTCERT`, else the system's roots).
    pub root_cert: Option<std::path::PathBuf>,
}

/// `%XX` escapes decoded (a URL's query value, an object store's path part); a `%`
/// not followed by two hex digits stays as it is.
pub fn percent_decoded(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        match (
            b[i],
            b.get(i + 1).copied().and_then(hex),
            b.get(i + 2).copied().and_then(hex),
        ) {
            (b'%', Some(h), Some(l)) => {
                out.push((h * 16 + l) as u8);
                i += 3;
            }
            (c, _, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

impl TlsMode {
    /// libpq's `sslmode` values; `None` for another.
    pub fn parse(v: &str) -> Option<TlsMode> {
        match v {
            "disable" => Some(TlsMode::Disable),
            "allow" | "prefer" => Some(TlsMode::Prefer),
            "require" | "verify-ca" | "verify-full" => Some(TlsMode::Require),
            _ => None,
        }
    }
}

impl PgUrl {
    /// Splits `url`'s TLS settings off. A server's certificate is always checked (its
    /// chain against the roots, its name against the host), as `verify-full` does.
    pub fn parse(url: &str) -> Result<PgUrl, PgUrlError> {
        let Some((head, query)) = url.split_once('?') else {
            return Ok(PgUrl {
                url: url.to_string(),
                tls: None,
                root_cert: None,
            });
        };
        let mut kept = Vec::new();
        let (mut tls, mut root_cert) = (None, None);
        for kv in query.split('&').filter(|kv| !kv.is_empty()) {
            let (k, v) = kv.split_once('=').unwrap_or((kv, ""));
            match k {
                "sslmode" => {
                    let v = percent_decoded(v);
                    let mode = TlsMode::parse(&v)
                        .ok_or_else(|| PgUrlError::SslMode { value: v.clone() })?;
                    tls = Some(mode);
                }
                "sslrootcert" => {
                    let v = percent_decoded(v);
                    if v.is_empty() {
                        return Err(PgUrlError::NoRootCert);
                    }
                    root_cert = Some(std::path::PathBuf::from(v));
                }
                _ => kept.push(kv),
            }
        }
        let url = if kept.is_empty() {
            head.to_string()
        } else {
            format!("{head}?{}", kept.join("&"))
        };
        Ok(PgUrl {
            url,
            tls,
            root_cert,
        })
    }
}

/// A URL as logs, errors and `/healthz` may show it: everything before the last `@` of
/// its authority (the user and the password, however the password is spelled: a `/`,
/// `#` or `?` in it included) is `***`, and so is the value of every query parameter
/// whose name holds `password`. Nothing of a password survives; what is left is enough
/// to tell which server and database are meant.
pub fn redact(url: &str) -> String {
    let Some(scheme_end) = url.find("://").map(|i| i + 3) else {
        return url.to_string();
    };
    let rest = &url[scheme_end..];
    let rest = match rest.rfind('@') {
        // The last `@` ends the user info: what a parser takes as the host follows it.
        Some(at) => format!("***{}", &rest[at..]),
        None => rest.to_string(),
    };
    let masked = match rest.split_once('?') {
        Some((head, q)) => {
            let params: Vec<String> = q
                .split('&')
                .map(|kv| match kv.split_once('=') {
                    Some((k, _)) if k.to_ascii_lowercase().contains("password") => {
                        format!("{k}=***")
                    }
                    _ => kv.to_string(),
                })
                .collect();
            format!("{head}?{}", params.join("&"))
        }
        None => rest,
    };
    format!("{}{masked}", &url[..scheme_end])
}

/// The machine's host name (empty when it cannot be read).
fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname writes at most that many
    // bytes and the result is cut at the first NUL (or the buffer's end).
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if rc != 0 {
        return String::new();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

#[cfg(test)]
mod tests {
    #[test]
    fn tls_settings_are_split_off_the_url_as_libpq_reads_them() {
        let p = PgUrl::parse("postgres://u@db/x?sslmode=verify-full&sslrootcert=%2Fetc%2Fca%20lab.pem&connect_timeout=5").unwrap();
        assert_eq!(p.url, "postgres://u@db/x?connect_timeout=5");
        assert_eq!(p.tls, Some(TlsMode::Require));
        assert_eq!(
            p.root_cert,
            Some(std::path::PathBuf::from("/etc/ca lab.pem"))
        );
        let p = PgUrl::parse("postgres://u@db/x").unwrap();
        assert_eq!(
            (p.url.as_str(), p.tls, p.root_cert),
            ("postgres://u@db/x", None, None)
        );
        for (mode, want) in [
            ("disable", TlsMode::Disable),
            ("allow", TlsMode::Prefer),
            ("prefer", TlsMode::Prefer),
            ("require", TlsMode::Require),
            ("verify-ca", TlsMode::Require),
        ] {
            let p = PgUrl::parse(&format!("postgres://db/x?sslmode={mode}")).unwrap();
            assert_eq!(p.tls, Some(want), "{mode}");
            assert_eq!(p.url, "postgres://db/x");
        }
        assert!(PgUrl::parse("postgres://db/x?sslmode=always").is_err());
        assert!(PgUrl::parse("postgres://db/x?sslrootcert=").is_err());
        let c = StoreConfig {
            url: Some("postgres://u@db/x?sslmode=verify-full&sslrootcert=/ca.pem".into()),
        };
        assert!(matches!(c.target(), Ok(StoreTarget::Postgres(_))));
        let c = StoreConfig {
            url: Some("postgres://u@db/x?sslmode=sometimes".into()),
        };
        assert!(c.target().is_err());
    }

    use super::*;

    #[test]
    fn a_station_id_is_one_to_64_characters_of_the_set() {
        for ok in ["a", "bench-3", "lab2.site_b", &"x".repeat(64)] {
            assert_eq!(StationId::new(ok).unwrap().as_str(), ok);
        }
        for bad in ["", &"x".repeat(65), "a b", "a/b", "é", "a:b", "a\n"] {
            assert_eq!(
                StationId::new(bad),
                Err(StationError::BadId { id: bad.into() }),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn an_unset_id_is_the_host_name() {
        let got = StationConfig::default().resolve();
        let host = host_name();
        match StationId::new(&host) {
            Ok(id) => assert_eq!(got, Ok(id)),
            Err(_) => assert_eq!(got, Err(StationError::BadHostName { host })),
        }
    }

    #[test]
    fn the_store_url_is_sqlite_or_postgres() {
        let t = |u: Option<&str>| {
            StoreConfig {
                url: u.map(String::from),
            }
            .target()
        };
        assert_eq!(t(None), Ok(StoreTarget::Local));
        assert_eq!(t(Some("sqlite:")), Ok(StoreTarget::Local));
        assert_eq!(
            t(Some("postgres://lab@db:5432/results")),
            Ok(StoreTarget::Postgres(
                "postgres://lab@db:5432/results".into()
            ))
        );
        assert!(matches!(
            t(Some("postgresql://db/results")),
            Ok(StoreTarget::Postgres(_))
        ));
        assert_eq!(
            t(Some("POSTGRES://lab@db/results")),
            Ok(StoreTarget::Postgres("postgres://lab@db/results".into()))
        );
        for bad in [
            "postgres://",
            "postgres://db:99999/x",
            "postgres://u:pw@db/x?nosuch=1",
        ] {
            let e = t(Some(bad)).unwrap_err();
            assert!(
                matches!(e, StationError::BadPostgresUrl { .. }),
                "{bad}: {e}"
            );
            assert!(!e.to_string().contains("pw@"), "{e}");
        }
        assert_eq!(
            t(Some("mysql://u:secret@db/x")),
            Err(StationError::BadUrl {
                url: "mysql://***@db/x".into()
            })
        );
    }

    #[test]
    fn a_password_in_a_url_is_never_shown() {
        // However the password is spelled: a libpq parser takes everything up to the
        // last `@` as the user info.
        for (url, shown) in [
            (
                "postgres://lab:s3cr@t@db:5432/r?sslmode=disable",
                "postgres://***@db:5432/r?sslmode=disable",
            ),
            (
                "postgres://pwuser:le/ak#1?x@127.0.0.1:55432/pwdb",
                "postgres://***@127.0.0.1:55432/pwdb",
            ),
            ("postgres://u:a?b@h/d", "postgres://***@h/d"),
            ("postgres://lab@db/r", "postgres://***@db/r"),
            (
                "postgres://db/r?password=le%2Fak&sslmode=disable",
                "postgres://db/r?password=***&sslmode=disable",
            ),
            (
                "postgres://db/r?user=x&PassWord=y",
                "postgres://db/r?user=x&PassWord=***",
            ),
            ("postgres://db/r", "postgres://db/r"),
            ("sqlite:", "sqlite:"),
        ] {
            assert_eq!(redact(url), shown, "{url}");
        }
        assert_eq!(
            format!("{:?}", StoreTarget::Postgres("postgres://a:pw@h/d".into())),
            "Postgres(postgres://***@h/d)"
        );
    }
}
