//! Store-and-forward: a thread that sends the outbox to the central store, in order,
//! and keeps trying while the store is unreachable.
//!
//! A station whose central store is down (PostgreSQL stopped, the network cut,
//! credentials rejected) keeps working: its rows are in its own database and their
//! entries in the outbox, which survives a restart and `kill -9`. The forwarder sends
//! the oldest entries as one transaction and removes them from the outbox only after
//! the central commit; a crash in between sends them again, which the central store's
//! revision rule makes a no-op. So nothing is lost and nothing is doubled.
//!
//! Retries back off from [`BACKOFF_FIRST`] to [`BACKOFF_MOST`]; each failure is kept
//! in [`ForwardStatus`] (shown by `/healthz` and `/metrics`) and logged when it first
//! happens and when the store answers again.

use super::central::{Central, Forwarded};
use super::station::redact;
use super::{OutboxKind, StationId, Store};
use std::collections::HashSet;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Entries sent in one central transaction.
pub const BATCH: usize = 256;

/// The wait before the first retry.
pub const BACKOFF_FIRST: Duration = Duration::from_millis(250);

/// The longest wait between retries.
pub const BACKOFF_MOST: Duration = Duration::from_secs(30);

/// How often an empty outbox is looked at again.
pub const IDLE: Duration = Duration::from_millis(200);

/// How often an idle connection is checked, so that `/healthz` sees a store that went
/// away while nothing was to be sent.
pub const PING: Duration = Duration::from_secs(5);

/// What the forwarder has done and where it stands.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ForwardStatus {
    /// The central store, its password masked.
    pub target: String,
    /// Whether the last attempt reached the store.
    pub connected: bool,
    /// Why the last attempt failed (`None` once one succeeds).
    pub last_error: Option<String>,
    /// Entries forwarded since the start.
    pub forwarded: u64,
    /// Attempts that failed since the start.
    pub failures: u64,
    /// When the central transaction under way began (`None`: none is).
    pub busy_since: Option<Instant>,
}

/// The running forwarder. Dropping it (or [`Forwarder::stop`]) ends the thread at
/// its next wait, without waiting for it; what is still queued stays in the outbox for
/// the next start.
pub struct Forwarder {
    status: Arc<Mutex<ForwardStatus>>,
    /// Never sent on: dropping it (with the Forwarder) is the stop, and the thread's
    /// wait ends at once. The thread is not joined: a central transaction under way on
    /// a server that stopped answering could hold a join, and so the daemon's exit,
    /// for ever; what it had not sent stays in the outbox (an unfinished transaction is
    /// rolled back by the server), for the next start.
    _stop: flume::Sender<()>,
}

impl Forwarder {
    /// Starts forwarding `store`'s outbox to the PostgreSQL store at `url`. A row that
    /// names no station (written before the store named one) is `station`'s.
    pub fn start(store: Arc<Store>, url: String, station: StationId) -> std::io::Result<Forwarder> {
        let status = Arc::new(Mutex::new(ForwardStatus {
            target: redact(&url),
            ..Default::default()
        }));
        let (stop, stopped) = flume::bounded(1);
        let shared = status.clone();
        std::thread::Builder::new()
            .name("stagecal-forward".into())
            .spawn(move || run(&store, &url, &station, &shared, &stopped))?;
        Ok(Forwarder {
            status,
            _stop: stop,
        })
    }

    /// A copy of the status.
    pub fn status(&self) -> ForwardStatus {
        crate::sync::lock(&self.status, "forward status").clone()
    }

    /// A copy of the status, with what `read` finds under the same hold of its lock.
    /// Every store change that a count of the status counts is made under that lock,
    /// so the counts and what `read` finds in the store are of one moment: an entry
    /// is either still queued or counted, never neither or both.
    pub fn status_with<T>(&self, read: impl FnOnce() -> T) -> (ForwardStatus, T) {
        let s = crate::sync::lock(&self.status, "forward status");
        let found = read();
        (s.clone(), found)
    }

    /// Ends the thread at its next wait, without waiting for it (as dropping does).
    pub fn stop(self) {}
}

/// Why one round did not forward.
enum Round {
    /// Entries went.
    Sent,
    /// Nothing waits.
    Empty,
    /// A connection attempt is under way (it has not answered yet).
    Connecting,
    /// It failed; the message says why.
    Failed(String),
}

/// The longest a connection attempt may go unanswered before it counts as failed (the
/// client's own `connect_timeout` covers only the TCP connect, not a server that
/// accepts and then says nothing).
pub const CONNECT_LIMIT: Duration = Duration::from_secs(10);

/// How long one central transaction may go unanswered before `/healthz` says the store
/// stalls (a server-side `statement_timeout` of the same length ends a lock wait; a
/// server that stopped answering is only seen from here).
pub const STALL: Duration = Duration::from_secs(30);

/// A connection attempt on a thread of its own, so that a server that never answers
/// holds that thread only: one attempt at a time, polled by the forwarder.
struct Attempt {
    answer: flume::Receiver<Result<Central, super::central::CentralError>>,
    since: Instant,
}

impl Attempt {
    fn start(url: &str, claim: Option<(String, String)>) -> Attempt {
        let (tx, answer) = flume::bounded(1);
        let url = url.to_string();
        // A thread that cannot be spawned is an attempt that never answers: it fails
        // at CONNECT_LIMIT like one.
        let _ = std::thread::Builder::new()
            .name("stagecal-connect".into())
            .spawn(move || {
                let connected = Central::connect(&url).and_then(|mut c| match &claim {
                    Some((station, instance)) => c.claim(station, instance).map(|()| c),
                    None => Ok(c),
                });
                let _ = tx.send(connected);
            });
        Attempt {
            answer,
            since: Instant::now(),
        }
    }
}

impl ForwardStatus {
    /// What is wrong with the central store now, for `/healthz` and `/metrics`: the last
    /// attempt's error, or a transaction unanswered for longer than [`STALL`].
    pub fn problem(&self) -> Option<String> {
        if let Some(e) = &self.last_error {
            return Some(e.clone());
        }
        self.busy_since
            .map(|t| t.elapsed())
            .filter(|d| *d > STALL)
            .map(|d| {
                format!(
                    "the central store has not answered for {:.0} s (a transaction is under way)",
                    d.as_secs_f64()
                )
            })
    }
}

/// The forwarder's state between rounds.
struct Link<'a> {
    store: &'a Store,
    url: &'a str,
    station: &'a StationId,
    status: &'a Mutex<ForwardStatus>,
    central: Option<Central>,
    attempt: Option<Attempt>,
    checked: Instant,
    /// This data directory's mark, claimed with the station id at each connection.
    instance: Option<String>,
}

fn run(
    store: &Store,
    url: &str,
    station: &StationId,
    status: &Mutex<ForwardStatus>,
    stopped: &flume::Receiver<()>,
) {
    let mut link = Link {
        store,
        url,
        station,
        status,
        central: None,
        attempt: None,
        checked: Instant::now(),
        instance: store.instance().ok().flatten(),
    };
    let mut backoff = BACKOFF_FIRST;
    loop {
        let wait = match link.round() {
            Round::Sent => {
                let mut s = crate::sync::lock(status, "forward status");
                if s.last_error.is_some() {
                    tracing::info!(target = %s.target, "the central store answers again; forwarding the outbox");
                }
                s.connected = true;
                s.last_error = None;
                backoff = BACKOFF_FIRST;
                Duration::ZERO
            }
            Round::Empty => {
                let mut s = crate::sync::lock(status, "forward status");
                if link.central.is_some() {
                    if s.last_error.is_some() {
                        tracing::info!(target = %s.target, "the central store answers again");
                    }
                    s.connected = true;
                    s.last_error = None;
                }
                backoff = BACKOFF_FIRST;
                IDLE
            }
            Round::Connecting => IDLE,
            Round::Failed(why) => {
                link.central = None;
                let mut s = crate::sync::lock(status, "forward status");
                if s.last_error.is_none() {
                    tracing::warn!(target = %s.target, error = %why, "the central store is unreachable; results wait in the outbox");
                }
                s.connected = false;
                s.last_error = Some(why);
                s.failures += 1;
                let w = backoff;
                backoff = (backoff * 2).min(BACKOFF_MOST);
                w
            }
        };
        match stopped.recv_timeout(wait) {
            Err(flume::RecvTimeoutError::Timeout) => {}
            Ok(()) | Err(flume::RecvTimeoutError::Disconnected) => return,
        }
    }
}

impl Link<'_> {
    /// A connection: the one held, or the answer of the attempt under way (started
    /// when none is). `Err(None)`: not answered yet.
    fn connected(&mut self) -> Result<&mut Central, Option<String>> {
        if self.central.is_none() {
            let claim = self
                .instance
                .as_ref()
                .map(|i| (self.station.to_string(), i.clone()));
            let attempt = self
                .attempt
                .get_or_insert_with(|| Attempt::start(self.url, claim));
            match attempt.answer.try_recv() {
                Ok(Ok(c)) => {
                    self.attempt = None;
                    self.checked = Instant::now();
                    self.central = Some(c);
                }
                Ok(Err(e)) => {
                    self.attempt = None;
                    return Err(Some(crate::outcome::sentence(&e)));
                }
                Err(flume::TryRecvError::Empty) => {
                    let waited = attempt.since.elapsed();
                    if waited < CONNECT_LIMIT {
                        return Err(None);
                    }
                    // Still unanswered: said so; the attempt stays the one polled, so a
                    // server that never answers holds one thread, not one per retry.
                    return Err(Some(format!(
                        "cannot connect to the central store {}: no answer within {:.0} s",
                        redact(self.url),
                        waited.as_secs_f64()
                    )));
                }
                Err(flume::TryRecvError::Disconnected) => {
                    self.attempt = None;
                    return Err(Some(format!(
                        "cannot connect to the central store {}: the attempt ended without an answer",
                        redact(self.url)
                    )));
                }
            }
        }
        self.central.as_mut().ok_or(None)
    }

    /// One round: the oldest entries, the rows they name, one central transaction, then
    /// the entries removed. With nothing to send it connects (at the start, and after a
    /// failure) or checks the connection every [`PING`].
    fn round(&mut self) -> Round {
        let entries = match self.store.outbox(BATCH) {
            Ok(e) => e,
            Err(e) => return Round::Failed(crate::outcome::sentence(&e)),
        };
        let Some(last) = entries.last().map(|e| e.seq) else {
            let ping_due = self.checked.elapsed() >= PING;
            return match self.connected() {
                Err(None) => Round::Connecting,
                Err(Some(why)) => Round::Failed(why),
                Ok(c) if ping_due => {
                    let r = c.ping();
                    self.checked = Instant::now();
                    match r {
                        Ok(()) => Round::Empty,
                        Err(e) => Round::Failed(crate::outcome::sentence(&e)),
                    }
                }
                Ok(_) => Round::Empty,
            };
        };
        let batch = match self.batch(&entries) {
            Ok(b) => b,
            Err(e) => return Round::Failed(crate::outcome::sentence(&e)),
        };
        let status = self.status;
        let c = match self.connected() {
            Ok(c) => c,
            Err(None) => return Round::Connecting,
            Err(Some(why)) => return Round::Failed(why),
        };
        crate::sync::lock(status, "forward status").busy_since = Some(Instant::now());
        let applied = c.apply(&batch);
        crate::sync::lock(status, "forward status").busy_since = None;
        if let Err(e) = applied {
            return Round::Failed(crate::outcome::sentence(&e));
        }
        // Removed and counted under one hold of the status lock, under which
        // `status_with` reads the outbox: `/healthz` never shows these entries neither
        // waiting nor counted, nor both.
        let mut s = crate::sync::lock(status, "forward status");
        match self.store.outbox_done(last) {
            Ok(()) => {
                s.forwarded += entries.len() as u64;
                Round::Sent
            }
            Err(e) => Round::Failed(crate::outcome::sentence(&e)),
        }
    }

    /// The rows `entries` name, as they are now; a row named twice goes once, and a
    /// row deleted locally since is not sent.
    fn batch(&self, entries: &[super::OutboxEntry]) -> Result<Vec<Forwarded>, super::StoreError> {
        let mut seen = HashSet::new();
        let mut batch = Vec::with_capacity(entries.len());
        for e in entries {
            if !seen.insert((e.kind, e.key.as_str())) {
                continue;
            }
            let found = match e.kind {
                OutboxKind::Session => self.store.session_to_forward(&e.key).map(|f| {
                    f.map(|(session, st)| Forwarded::Session {
                        station: st.unwrap_or_else(|| self.station.to_string()),
                        session,
                    })
                }),
                OutboxKind::Run => self.store.run_to_forward(&e.key).map(|f| {
                    f.map(|(run, st)| Forwarded::Run {
                        station: st.unwrap_or_else(|| self.station.to_string()),
                        run,
                    })
                }),
            };
            match found {
                Ok(Some(f)) => batch.push(f),
                Ok(None) => {}
                Err(e) => return Err(e),
            }
        }
        Ok(batch)
    }
}

impl std::fmt::Debug for Forwarder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Forwarder")
            .field("status", &self.status())
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_transaction_unanswered_past_the_stall_limit_is_a_problem() {
        let mut s = ForwardStatus::default();
        assert_eq!(s.problem(), None);
        s.busy_since = Some(Instant::now());
        assert_eq!(
            s.problem(),
            None,
            "a transaction under way is no problem yet"
        );
        s.busy_since = Instant::now().checked_sub(STALL + Duration::from_secs(1));
        let p = s.problem().expect("a stall");
        assert!(p.contains("has not answered for 31 s"), "{p}");
        s.last_error = Some("refused".into());
        assert_eq!(
            s.problem().as_deref(),
            Some("refused"),
            "the error comes first"
        );
    }
}
