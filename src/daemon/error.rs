//! Why the daemon could not start, recover, serve or stop: its own error, so that the
//! command line (`serve`) picks the exit status from the cause and the API answers
//! from the same sentence.
//!
//! Each variant that wraps another room's error returns that error itself as its
//! `source()`, so a caller walking the chain (`cli::exit_code`) still finds a
//! [`crate::outcome::Unusable`], a [`crate::datadir::LockError`] or a
//! [`crate::format::FormatError`]; the message repeats the cause's text, which
//! [`crate::outcome::sentence`] prints once.

/// A failure of the daemon's own work (not of one request: that is an `ApiError`).
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// A file, a socket or a thread of the daemon's.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// An input it cannot use (a listen address taken, a directory it cannot write).
    #[error("{0}")]
    Unusable(#[from] crate::outcome::Unusable),
    /// Another process owns the data or recordings directory.
    #[error("{0}")]
    Lock(#[from] crate::datadir::LockError),
    /// The store could not be opened, read or written.
    #[error("{0}")]
    Store(#[from] crate::store::StoreError),
    /// A recording could not be read or rewritten.
    #[error("{0}")]
    Format(#[from] crate::format::FormatError),
    /// A stored report that is not JSON of the report's shape.
    #[error("a stored report cannot be read: {0}")]
    Report(#[from] serde_json::Error),
    /// A configured address (`daemon.bind`, `foxglove.bind`) that is not `IP:PORT`.
    #[error("{key} {value:?} is not an address (IP:PORT): {source}")]
    Address {
        /// The configuration key.
        key: &'static str,
        /// Its value.
        value: String,
        /// Why it does not parse.
        #[source]
        source: std::net::AddrParseError,
    },
    /// `[station] id` (or the host name standing for it) or `[store] url` that cannot be
    /// used.
    #[error("{0}")]
    Station(#[from] crate::store::StationError),
    /// The forwarder's thread could not be started.
    #[error("cannot start forwarding to the central store: {0}")]
    Forward(#[source] std::io::Error),
    /// `[archive]` cannot be used (its URL, its directory, the object store's client).
    #[error("{0}")]
    Archive(#[from] crate::archive::ArchiveError),
    /// A recording that replay cannot analyse (its reason is in the log).
    #[error("{0}: the recording cannot be analyzed")]
    NotAnalyzable(String),
    /// The journal of writes the store could not take (`daemon::pending`) cannot be
    /// read: it is their only copy, so the daemon does not start past it.
    #[error("{0}")]
    Journal(#[from] super::pending::JournalError),
    /// A task on the blocking pool that panicked or was cancelled.
    #[error("a task of the daemon did not finish: {0}")]
    Task(#[from] tokio::task::JoinError),
}

impl DaemonError {
    /// Whether the cause is an input the user gave (a configured address): exit 2. The
    /// wrapped inputs (`Unusable`, `LockError`, `FormatError`) are found on the chain.
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            DaemonError::Address { .. } | DaemonError::Station(_) | DaemonError::Journal(_)
        ) || matches!(self, DaemonError::Archive(e) if !matches!(e, crate::archive::ArchiveError::Runtime(_)))
    }
}

#[cfg(test)]
mod tests {
    use super::DaemonError;

    #[test]
    fn a_wrapped_cause_stays_on_the_chain_and_is_said_once() {
        let e = DaemonError::from(crate::outcome::Unusable::new(
            "cannot listen on 127.0.0.1:1",
            std::io::Error::from(std::io::ErrorKind::AddrInUse),
        ));
        let source = std::error::Error::source(&e).expect("a source");
        assert!(source.is::<crate::outcome::Unusable>());
        assert_eq!(
            crate::outcome::sentence(&e),
            "cannot listen on 127.0.0.1:1: address in use"
        );
        assert!(!e.is_input());
    }

    #[test]
    fn a_configured_address_that_does_not_parse_is_an_input() {
        let value = "localhost";
        let e = DaemonError::Address {
            key: "daemon.bind",
            value: value.into(),
            source: value.parse::<std::net::SocketAddr>().unwrap_err(),
        };
        assert!(e.is_input());
        assert_eq!(
            e.to_string(),
            "daemon.bind \"localhost\" is not an address (IP:PORT): invalid socket address syntax"
        );
    }
}
