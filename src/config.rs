//! The TOML configuration file: it describes the pipeline (capture parameters now;
//! sources, schedules and the daemon later). Unknown keys are errors; every field has
//! a default, so an empty file is a valid configuration.
//!
//! The file is composed of sections each owned by the room that uses it
//! (`[capture]`: [`crate::align::CaptureConfig`]; `[nightly]`:
//! [`crate::nightly::NightlyConfig`]; `[daemon]`: [`DaemonConfig`], here): this room sits
//! above its sections' owners and below the daemon and the command line, which read it.

use crate::align::CaptureConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The whole configuration file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Settle detection and point capture (see `align`).
    pub capture: CaptureConfig,
    /// The daemon (`stagecal serve`).
    pub daemon: DaemonConfig,
    /// The daemon's nightly report (`at`, output directory, nights of trend).
    pub nightly: crate::nightly::NightlyConfig,
    /// The daemon's Foxglove live view (`bind`, `enabled`).
    pub foxglove: FoxgloveConfig,
    /// The operator console served at `/` (the pace of its live trace).
    pub console: ConsoleConfig,
    /// This station's identity (`id`, default the host name).
    pub station: crate::store::StationConfig,
    /// Where the station's results go besides its own database (`url`).
    pub store: crate::store::StoreConfig,
    /// Where finished recordings are kept besides the recordings directory (`url`,
    /// `keep_local_days`).
    pub archive: crate::archive::ArchiveConfig,
    /// The lab's asset register (`file`): the stages and instruments sessions name,
    /// the certificates whose figures their budgets use.
    pub assets: crate::assets::AssetsConfig,
}

/// `[foxglove]`: the daemon's live view for the Foxglove app (its WebSocket protocol).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FoxgloveConfig {
    /// Listen address (port 0: any free port; `serve` prints the one it got).
    pub bind: String,
    /// Unset: on when `bind` is a loopback address, off otherwise. `true`: on (a
    /// failure to listen stops the daemon), `false`: off.
    pub enabled: Option<bool>,
}

impl Default for FoxgloveConfig {
    fn default() -> Self {
        FoxgloveConfig {
            bind: "127.0.0.1:8765".into(),
            enabled: None,
        }
    }
}

/// `[console]`: the operator console (`src/daemon/console`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConsoleConfig {
    /// `preview` events a second of wall time on a session's event stream (the live
    /// trace: means over windows of data, never the raw blocks; `pipeline::preview`), Hz.
    pub preview_hz: f64,
}

/// `console.preview_hz`, Hz.
pub const PREVIEW_HZ: (f64, f64) = (10.0, 50.0);

impl Default for ConsoleConfig {
    fn default() -> Self {
        ConsoleConfig {
            preview_hz: crate::pipeline::live::PREVIEW_HZ,
        }
    }
}

impl FoxgloveConfig {
    /// Checks `bind`.
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        if self.bind.parse::<std::net::SocketAddr>().is_err() {
            return Err((
                "foxglove.bind",
                "must be an IP address and port, like \"127.0.0.1:8765\"",
            ));
        }
        Ok(())
    }
}

impl ConsoleConfig {
    /// Checks the range of the preview rate.
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        let (lo, hi) = PREVIEW_HZ;
        if !(self.preview_hz.is_finite() && self.preview_hz >= lo && self.preview_hz <= hi) {
            return Err(("console.preview_hz", "must be between 10 and 50 Hz"));
        }
        Ok(())
    }
}

/// `[daemon]`: where the daemon listens and keeps its files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonConfig {
    /// Listen address. The default is loopback only; expose it on purpose.
    pub bind: String,
    /// Directory of recordings (sessions write here; `/recordings` lists it).
    pub recordings_dir: std::path::PathBuf,
    /// Data directory (the SQLite results store).
    pub data_dir: std::path::PathBuf,
    /// When set, every mutating request needs `Authorization: Bearer <token>`.
    pub auth_token: Option<String>,
    /// The listener's TLS certificate chain, PEM (with `tls_key`: HTTPS only).
    pub tls_cert: Option<std::path::PathBuf>,
    /// The private key of `tls_cert`, PEM (PKCS#8, PKCS#1 or SEC1).
    pub tls_key: Option<std::path::PathBuf>,
    /// Longest time SIGINT, SIGTERM or SIGHUP waits for sessions to finalize, s.
    pub shutdown_timeout_s: f64,
    /// Largest request body, bytes (bigger: 413).
    pub max_body_bytes: usize,
    /// Most sessions running at once (more: 409).
    pub max_sessions: usize,
    /// Time between chunk flushes of a live session's recording while data arrives
    /// (the daemon's per-session timer, on tokio's clock), s.
    pub flush_interval_s: f64,
    /// Longest time one request may take, from its first byte to its response
    /// (reading a body that never ends included): past it the answer is 503, s. A
    /// request head must arrive within it too, or the connection is closed.
    pub request_timeout_s: f64,
    /// Most HTTP connections open at once; further clients wait to be accepted.
    pub max_connections: usize,
    /// Host names (or IP addresses), without a port, the daemon answers besides the
    /// ones it always serves: its bind address's IP, `localhost`, `127.0.0.1` and
    /// `::1` (and any IP address when bound to an unspecified one). A request whose
    /// `Host` is none of them is refused (`daemon::guard`: DNS rebinding).
    pub allowed_hosts: Vec<String>,
}

impl Default for DaemonConfig {
    fn default() -> Self {
        DaemonConfig {
            bind: "127.0.0.1:8750".into(),
            recordings_dir: "recordings".into(),
            data_dir: "var".into(),
            auth_token: None,
            tls_cert: None,
            tls_key: None,
            shutdown_timeout_s: 10.0,
            max_body_bytes: 64 * 1024,
            max_sessions: 8,
            flush_interval_s: 1.0,
            request_timeout_s: 30.0,
            max_connections: 512,
            allowed_hosts: Vec::new(),
        }
    }
}

/// Why a configuration file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileError {
    /// It could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// It is not valid TOML for this schema.
    #[error("{path}: {source}")]
    Toml {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: toml::de::Error,
    },
    /// A `[nightly]` setting is out of range.
    #[error("{path}: nightly: {detail}")]
    Nightly {
        /// The file.
        path: String,
        /// What is wrong.
        detail: String,
    },
    /// A daemon setting is out of range.
    #[error("{path}: {field} {why}")]
    Daemon {
        /// The file.
        path: String,
        /// The field.
        field: &'static str,
        /// The rule (and the offending value, where there are several).
        why: std::borrow::Cow<'static, str>,
    },
    /// `[station] id` or `[store] url` cannot be used.
    #[error("{path}: {source}")]
    Station {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: crate::store::StationError,
    },
    /// `[assets] file` cannot be read or used.
    #[error("{path}: [assets] file: {source}")]
    Assets {
        /// The configuration file.
        path: String,
        /// The cause (the register's file and entry).
        #[source]
        source: crate::assets::AssetsError,
    },
    /// `[archive]` cannot be used.
    #[error("{path}: {source}")]
    Archive {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: crate::archive::ArchiveError,
    },
    /// A value is out of range.
    #[error("{path}: {source}")]
    Invalid {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: crate::align::CaptureConfigError,
    },
}

impl Config {
    /// Parses and validates a configuration file's text.
    pub fn from_toml(path: &str, text: &str) -> Result<Config, ConfigFileError> {
        let c: Config = toml::from_str(text).map_err(|source| ConfigFileError::Toml {
            path: path.to_string(),
            source,
        })?;
        c.capture
            .validate()
            .map_err(|source| ConfigFileError::Invalid {
                path: path.to_string(),
                source,
            })?;
        c.nightly.validate().map_err(|e| ConfigFileError::Nightly {
            path: path.to_string(),
            // With its causes: an instruments file's own error names the file and key.
            detail: crate::nightly::collect::full(&e),
        })?;
        c.daemon
            .validate()
            .map_err(|(field, why)| ConfigFileError::Daemon {
                path: path.to_string(),
                field,
                why,
            })?;
        c.foxglove
            .validate()
            .map_err(|(field, why)| ConfigFileError::Daemon {
                path: path.to_string(),
                field,
                why: why.into(),
            })?;
        c.console
            .validate()
            .map_err(|(field, why)| ConfigFileError::Daemon {
                path: path.to_string(),
                field,
                why: why.into(),
            })?;
        let station = |source| ConfigFileError::Station {
            path: path.to_string(),
            source,
        };
        c.station.validate().map_err(station)?;
        c.store.target().map_err(station)?;
        c.archive
            .target()
            .map_err(|source| ConfigFileError::Archive {
                path: path.to_string(),
                source,
            })?;
        // Read when the config is, so that a missing or bad register stops the daemon
        // at start, naming the file and the entry.
        if let Some(file) = &c.assets.file {
            crate::run::inputs::assets(file).map_err(|source| ConfigFileError::Assets {
                path: path.to_string(),
                source,
            })?;
        }
        Ok(c)
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<Config, ConfigFileError> {
        let name = path.display().to_string();
        let text =
            crate::datadir::inputs::read_config(path).map_err(|source| ConfigFileError::Io {
                path: name.clone(),
                source,
            })?;
        Config::from_toml(&name, &text)
    }
}

impl DaemonConfig {
    /// Checks the ranges (a timer of zero, negative or NaN seconds cannot be set) and
    /// the shape of `allowed_hosts`.
    pub fn validate(&self) -> Result<(), (&'static str, std::borrow::Cow<'static, str>)> {
        self.validate_ranges().map_err(|(f, why)| (f, why.into()))?;
        match (&self.tls_cert, &self.tls_key) {
            (Some(_), None) => {
                return Err((
                    "daemon.tls_key",
                    "is not set, but daemon.tls_cert is: give both (HTTPS) or neither (HTTP)"
                        .into(),
                ))
            }
            (None, Some(_)) => {
                return Err((
                    "daemon.tls_cert",
                    "is not set, but daemon.tls_key is: give both (HTTPS) or neither (HTTP)".into(),
                ))
            }
            _ => {}
        }
        for h in &self.allowed_hosts {
            if let Err(why) = host_entry(h) {
                return Err((
                    "daemon.allowed_hosts",
                    format!(
                        "has {h:?}: {why}; an entry is a host name or an IP address without a port, like \"stage-pc.lab\" or \"192.168.1.20\""
                    )
                    .into(),
                ));
            }
        }
        Ok(())
    }

    fn validate_ranges(&self) -> Result<(), (&'static str, &'static str)> {
        let within = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        if self.bind.parse::<std::net::SocketAddr>().is_err() {
            return Err((
                "daemon.bind",
                "must be an IP address and port, like \"127.0.0.1:8750\"",
            ));
        }
        // A token no client can send (empty, spaces, non-ASCII) would refuse every POST.
        if let Some(t) = &self.auth_token {
            if t.is_empty() || t.len() > 1024 || !t.bytes().all(|b| (0x21..=0x7e).contains(&b)) {
                return Err((
                    "daemon.auth_token",
                    "must be 1 to 1024 visible ASCII characters (no spaces), as sent in `Authorization: Bearer <token>`; leave it out for no token",
                ));
            }
        }
        if !within(self.shutdown_timeout_s, 0.1, 3600.0) {
            return Err((
                "daemon.shutdown_timeout_s",
                "must be between 0.1 and 3600 s",
            ));
        }
        if !within(self.flush_interval_s, 0.01, 60.0) {
            return Err(("daemon.flush_interval_s", "must be between 0.01 and 60 s"));
        }
        if !within(self.request_timeout_s, 0.1, 3600.0) {
            return Err(("daemon.request_timeout_s", "must be between 0.1 and 3600 s"));
        }
        if !(16..=65_536).contains(&self.max_connections) {
            return Err(("daemon.max_connections", "must be between 16 and 65536"));
        }
        if self.max_sessions == 0 {
            return Err(("daemon.max_sessions", "must be at least 1"));
        }
        if self.max_body_bytes < 1024 {
            return Err(("daemon.max_body_bytes", "must be at least 1024"));
        }
        Ok(())
    }
}

/// An `allowed_hosts` entry in the form a `Host` header is compared in: a DNS name in
/// lower case without a trailing dot, or an IP address (IPv6 without brackets). Refuses
/// what cannot be a host: a port, a wildcard, a scheme, a path, an empty name.
pub fn host_entry(entry: &str) -> Result<String, &'static str> {
    if let Ok(ip) = entry.parse::<std::net::IpAddr>() {
        return Ok(ip.to_string());
    }
    if entry.contains(':') {
        return Err("a port is not part of it (and an IPv6 address is written without brackets)");
    }
    if entry.contains('*') {
        return Err("wildcards are not supported: list each name");
    }
    let name = entry.strip_suffix('.').unwrap_or(entry);
    let label_ok = |l: &str| {
        !l.is_empty()
            && l.len() <= 63
            && !l.starts_with('-')
            && !l.ends_with('-')
            && l.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
    };
    if name.is_empty() || name.len() > 253 || !name.split('.').all(label_ok) {
        return Err("not a host name (labels of letters, digits, '-' and '_', joined by '.')");
    }
    Ok(name.to_ascii_lowercase())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn foxglove_section_defaults_and_bad_bind() {
        let c = Config::from_toml("s.toml", "").unwrap();
        assert_eq!(c.foxglove.bind, "127.0.0.1:8765");
        assert_eq!(c.foxglove.enabled, None);
        let c = Config::from_toml("s.toml", "[foxglove]\nenabled = false\n").unwrap();
        assert_eq!(c.foxglove.enabled, Some(false));
        let e = Config::from_toml("s.toml", "[foxglove]\nbind = \"localhost\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("foxglove.bind"), "{e}");
        assert!(Config::from_toml("s.toml", "[foxglove]\nport = 1\n").is_err());
    }

    /// A token no client can send would refuse every POST: refused at load, naming the
    /// key; one visible-ASCII character up to 1024 are tokens.
    #[test]
    fn an_auth_token_is_one_to_1024_visible_ascii_characters() {
        for bad in ["\"\"", "\" \"", "\"a b\"", "\"\\u00e9\"", "\"a\\tb\""] {
            let e = Config::from_toml("s.toml", &format!("[daemon]\nauth_token = {bad}\n"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("daemon.auth_token"), "{bad}: {e}");
        }
        let long = "x".repeat(1025);
        assert!(
            Config::from_toml("s.toml", &format!("[daemon]\nauth_token = \"{long}\"\n")).is_err()
        );
        for good in ["\"x\"", "\"Zm9v-YmFy_~!\""] {
            Config::from_toml("s.toml", &format!("[daemon]\nauth_token = {good}\n")).unwrap();
        }
        let max = "x".repeat(1024);
        Config::from_toml("s.toml", &format!("[daemon]\nauth_token = \"{max}\"\n")).unwrap();
    }

    #[test]
    fn a_bad_station_id_or_store_url_is_an_error_naming_the_file() {
        let c = Config::from_toml(
            "s.toml",
            "[station]\nid = \"bench-3\"\n[store]\nurl = \"postgres://lab@db/results\"\n",
        )
        .unwrap();
        assert_eq!(c.station.id.as_deref(), Some("bench-3"));
        assert_eq!(
            c.store.target().unwrap(),
            crate::store::StoreTarget::Postgres("postgres://lab@db/results".into())
        );
        for (text, want) in [
            ("[station]\nid = \"a b\"\n", "station id \"a b\""),
            ("[station]\nid = \"\"\n", "station id \"\""),
            (
                "[store]\nurl = \"mysql://u:pw@h/d\"\n",
                "store.url \"mysql://***@h/d\"",
            ),
            ("[store]\nhost = \"db\"\n", "unknown field `host`"),
            ("[store]\nurl = \"postgres://\"\n", "it names no host"),
            (
                "[store]\nurl = \"postgres://u:pw@db:99999/x\"\n",
                "cannot be used",
            ),
        ] {
            let e = Config::from_toml("s.toml", text).unwrap_err().to_string();
            assert!(e.starts_with("s.toml: "), "{e}");
            assert!(e.contains(want), "{text}: {e}");
            assert!(!e.contains("pw@"), "{e}");
        }
    }

    #[test]
    fn empty_file_is_the_defaults_and_unknown_keys_are_errors() {
        assert_eq!(Config::from_toml("a", "").unwrap(), Config::default());
        let c = Config::from_toml("a", "[capture]\nband_um = 0.1\n").unwrap();
        assert_eq!(c.capture.band_um, 0.1);
        let e = Config::from_toml("a", "[capture]\nbandwidth = 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bandwidth"), "{e}");
        let e = Config::from_toml("a", "[capture]\ndwell_s = -1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("capture.dwell_s"), "{e}");
    }

    /// `deploy/stagecal.toml` is the documented example: it parses, it shows exactly the
    /// defaults, and it names every key there is (so a new key cannot go undocumented).
    #[test]
    fn the_deploy_example_parses_to_the_defaults_and_shows_every_key() {
        let text = include_str!("../deploy/stagecal.toml");
        let c = Config::from_toml("deploy/stagecal.toml", text).unwrap();
        assert_eq!(c, Config::default());
        let shown: toml::Table = toml::from_str(text).unwrap();
        let all = toml::Table::try_from(Config::default()).unwrap();
        for (section, keys) in &all {
            let keys = keys.as_table().unwrap();
            let example = shown
                .get(section)
                .and_then(toml::Value::as_table)
                .unwrap_or_else(|| panic!("[{section}] is not in the example"));
            for key in keys.keys() {
                assert!(
                    example.contains_key(key),
                    "{section}.{key} is not in the example"
                );
            }
        }
        // The optional keys are shown commented out.
        for key in ["auth_token", "tls_cert", "tls_key"] {
            assert!(text.contains(&format!("# {key} = ")), "{key}");
        }
    }

    #[test]
    fn daemon_timers_and_limits_out_of_range_are_errors_not_panics() {
        for (text, field) in [
            ("flush_interval_s = 0", "daemon.flush_interval_s"),
            ("flush_interval_s = -1.0", "daemon.flush_interval_s"),
            ("flush_interval_s = nan", "daemon.flush_interval_s"),
            ("shutdown_timeout_s = -5", "daemon.shutdown_timeout_s"),
            ("shutdown_timeout_s = inf", "daemon.shutdown_timeout_s"),
            ("max_sessions = 0", "daemon.max_sessions"),
            ("max_body_bytes = 10", "daemon.max_body_bytes"),
            ("bind = \"localhost\"", "daemon.bind"),
            ("request_timeout_s = 0", "daemon.request_timeout_s"),
            ("request_timeout_s = nan", "daemon.request_timeout_s"),
            ("max_connections = 15", "daemon.max_connections"),
            ("max_connections = 100000", "daemon.max_connections"),
            (
                "allowed_hosts = [\"stage-pc.lab:8750\"]",
                "daemon.allowed_hosts",
            ),
            ("allowed_hosts = [\"[::1]\"]", "daemon.allowed_hosts"),
            ("allowed_hosts = [\"\"]", "daemon.allowed_hosts"),
            ("allowed_hosts = [\"*.lab\"]", "daemon.allowed_hosts"),
            (
                "allowed_hosts = [\"http://stage-pc.lab\"]",
                "daemon.allowed_hosts",
            ),
            ("allowed_hosts = [\"stage pc\"]", "daemon.allowed_hosts"),
            ("allowed_hosts = [\"-stage.lab\"]", "daemon.allowed_hosts"),
            ("allowed_hosts = [\"a..b\"]", "daemon.allowed_hosts"),
        ] {
            let e = Config::from_toml("s.toml", &format!("[daemon]\n{text}\n"))
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with("s.toml: ") && e.contains(field),
                "{text}: {e}"
            );
        }
        let e = Config::from_toml("s.toml", "[nightly]\nnights = 0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("nightly.nights"), "{e}");
        // `[nightly] instruments`: read when the config is, so a missing or bad file
        // stops the daemon at start, naming the file (and the key).
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("bad.toml");
        std::fs::write(&bad, "[usb4432]\ngain_accuracy = -1\n").unwrap();
        let toml = |p: &std::path::Path| {
            format!("[nightly]\ninstruments = {:?}\n", p.display().to_string())
        };
        let e = Config::from_toml("s.toml", &toml(&bad))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("s.toml: nightly: ")
                && e.contains("bad.toml")
                && e.contains("usb4432.gain_accuracy"),
            "{e}"
        );
        let missing = dir.path().join("missing.toml");
        let e = Config::from_toml("s.toml", &toml(&missing))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.toml"), "{e}");
        let good = dir.path().join("cert.toml");
        std::fs::write(&good, "[usb4432]\ngain_accuracy = 0.0005\n").unwrap();
        let c = Config::from_toml("s.toml", &toml(&good)).unwrap();
        assert_eq!(c.nightly.instruments.as_deref(), Some(good.as_path()));
        for text in [
            "preview_hz = 9.9",
            "preview_hz = 51",
            "preview_hz = 0",
            "preview_hz = nan",
            "preview_hz = -20",
        ] {
            let e = Config::from_toml("s.toml", &format!("[console]\n{text}\n"))
                .unwrap_err()
                .to_string();
            assert_eq!(
                e, "s.toml: console.preview_hz must be between 10 and 50 Hz",
                "{text}"
            );
        }
        for hz in ["10", "50", "33.5"] {
            let c = Config::from_toml("s.toml", &format!("[console]\npreview_hz = {hz}\n"));
            assert_eq!(c.unwrap().console.preview_hz, hz.parse::<f64>().unwrap());
        }
        let c = Config::from_toml(
            "s.toml",
            "[daemon]\nallowed_hosts = [\"stage-pc.lab\", \"192.168.1.20\", \"::1\", \"Lab_PC.local.\"]\n",
        )
        .unwrap();
        assert_eq!(c.daemon.allowed_hosts.len(), 4);
        assert_eq!(host_entry("Lab_PC.local.").unwrap(), "lab_pc.local");
        assert_eq!(host_entry("0:0::1").unwrap(), "::1");
        let ok = "[daemon]\nflush_interval_s = 0.25\nshutdown_timeout_s = 2\n";
        assert_eq!(
            Config::from_toml("s.toml", ok)
                .unwrap()
                .daemon
                .flush_interval_s,
            0.25
        );
    }
}
