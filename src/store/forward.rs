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
use std::time::Duration;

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
}

/// The running forwarder. Dropping it (or [`Forwarder::stop`]) ends the thread at
/// its next wait; what is still queued stays in the outbox for the next start.
pub struct Forwarder {
    status: Arc<Mutex<ForwardStatus>>,
    /// Never sent on: dropping it is the stop (the thread's wait ends at once).
    stop: Option<flume::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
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
        let thread = std::thread::Builder::new()
            .name("stagecal-forward".into())
            .spawn(move || run(&store, &url, &station, &shared, &stopped))?;
        Ok(Forwarder {
            status,
            stop: Some(stop),
            thread: Some(thread),
        })
    }

    /// A copy of the status.
    pub fn status(&self) -> ForwardStatus {
        crate::sync::lock(&self.status, "forward status").clone()
    }

    /// Ends the thread and waits for it (at most one central transaction's time).
    pub fn stop(mut self) {
        self.end();
    }

    fn end(&mut self) {
        self.stop.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Forwarder {
    fn drop(&mut self) {
        self.end();
    }
}

/// Why one round did not forward.
enum Round {
    /// Entries went.
    Sent(usize),
    /// Nothing waits.
    Empty,
    /// It failed; the message says why.
    Failed(String),
}

fn run(
    store: &Store,
    url: &str,
    station: &StationId,
    status: &Mutex<ForwardStatus>,
    stopped: &flume::Receiver<()>,
) {
    let mut central: Option<Central> = None;
    let mut backoff = BACKOFF_FIRST;
    let mut checked = std::time::Instant::now();
    loop {
        let wait = match round(store, url, station, &mut central, &mut checked) {
            Round::Sent(n) => {
                let mut s = crate::sync::lock(status, "forward status");
                if s.last_error.is_some() {
                    tracing::info!(target = %s.target, "the central store answers again; forwarding the outbox");
                }
                s.connected = true;
                s.last_error = None;
                s.forwarded += n as u64;
                backoff = BACKOFF_FIRST;
                Duration::ZERO
            }
            Round::Empty => {
                let mut s = crate::sync::lock(status, "forward status");
                if central.is_some() {
                    if s.last_error.is_some() {
                        tracing::info!(target = %s.target, "the central store answers again");
                    }
                    s.connected = true;
                    s.last_error = None;
                }
                backoff = BACKOFF_FIRST;
                IDLE
            }
            Round::Failed(why) => {
                central = None;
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

/// One round: the oldest entries, the rows they name, one central transaction, then
/// the entries removed.
/// With nothing to send it connects (at the start, and after a failure) or checks
/// the connection every [`PING`].
fn round(
    store: &Store,
    url: &str,
    station: &StationId,
    central: &mut Option<Central>,
    checked: &mut std::time::Instant,
) -> Round {
    let entries = match store.outbox(BATCH) {
        Ok(e) => e,
        Err(e) => return Round::Failed(crate::outcome::sentence(&e)),
    };
    let Some(last) = entries.last().map(|e| e.seq) else {
        match central {
            None => match Central::connect(url) {
                Ok(c) => *central = Some(c),
                Err(e) => return Round::Failed(crate::outcome::sentence(&e)),
            },
            Some(c) if checked.elapsed() >= PING => {
                *checked = std::time::Instant::now();
                if let Err(e) = c.ping() {
                    return Round::Failed(crate::outcome::sentence(&e));
                }
            }
            Some(_) => {}
        }
        return Round::Empty;
    };
    // A row named twice in the batch goes once, as it is now.
    let mut seen = HashSet::new();
    let mut batch = Vec::with_capacity(entries.len());
    for e in &entries {
        if !seen.insert((e.kind, e.key.as_str())) {
            continue;
        }
        let found = match e.kind {
            OutboxKind::Session => store.session_to_forward(&e.key).map(|f| {
                f.map(|(session, st)| Forwarded::Session {
                    station: st.unwrap_or_else(|| station.to_string()),
                    session,
                })
            }),
            OutboxKind::Run => store.run_to_forward(&e.key).map(|f| {
                f.map(|(run, st)| Forwarded::Run {
                    station: st.unwrap_or_else(|| station.to_string()),
                    run,
                })
            }),
        };
        match found {
            Ok(Some(f)) => batch.push(f),
            // Deleted locally since: nothing to send.
            Ok(None) => {}
            Err(e) => return Round::Failed(crate::outcome::sentence(&e)),
        }
    }
    if central.is_none() {
        match Central::connect(url) {
            Ok(c) => *central = Some(c),
            Err(e) => return Round::Failed(crate::outcome::sentence(&e)),
        }
    }
    let Some(c) = central.as_mut() else {
        return Round::Failed("no connection".into());
    };
    if let Err(e) = c.apply(&batch) {
        return Round::Failed(crate::outcome::sentence(&e));
    }
    match store.outbox_done(last) {
        Ok(()) => Round::Sent(entries.len()),
        Err(e) => Round::Failed(crate::outcome::sentence(&e)),
    }
}

impl std::fmt::Debug for Forwarder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Forwarder")
            .field("status", &self.status())
            .finish()
    }
}
