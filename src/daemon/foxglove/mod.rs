//! The Foxglove live view (`[foxglove]`, `serve --foxglove ADDR`): the Foxglove SDK's
//! WebSocket server (the `foxglove` crate; no protocol of our own) publishing every live
//! session with the topics, schemas, encodings, bytes and log times of its recording.
//!
//! It owns the server, the topic names of each session and the drop counters. Each
//! session gets a [`SessionTap`] (the pipeline's [`Tap`](crate::pipeline::tap::Tap)):
//! a bounded queue to a publisher thread of its own, so the session thread never waits
//! for a viewer (see `session`).
//!
//! Late subscribers: whoever subscribes mid-session gets the session's header, every
//! point and every event so far first (then the live messages), so the points plot of
//! a view opened late is complete.
//!
//! Topic names: a session that starts while no other is published takes the recording's
//! own names (`/stage/preview`, ...), so `deploy/foxglove-layout.json` shows it live as
//! it shows a recording; a session that starts while another holds them is published
//! under `/sessions/{id}/...`. A session keeps its names for its whole life; every
//! channel carries the session's id in its metadata (`session_id`).
//!
//! What is counted (`/metrics`): messages the daemon dropped because a session's queue to
//! its publisher was full. Past the publisher, the SDK keeps one outbox per client
//! (`message_backlog_size` messages) and drops a slow client's *oldest* messages when it
//! is full, without blocking and without a count it exposes: those are not counted.

mod session;

pub use session::{encode, SessionTap};

use crate::config::FoxgloveConfig;
use crate::daemon::DaemonError;
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{ChannelId, Context, PartialMetadata, RawChannel, WebSocketServerHandle};
use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Messages queued from one session to its publisher before new ones are dropped: two
/// seconds of five channels in 100 ms blocks, with the derived topics.
pub const QUEUE_CAPACITY: usize = 1024;
/// Messages the SDK buffers per client before it drops that client's oldest.
pub const CLIENT_BACKLOG: usize = 1024;
/// Messages of one topic kept for new subscribers (`/calibration/point`, `/events`).
pub const REPLAY_MAX: usize = 10_000;
/// Ended sessions whose drop counters `/metrics` shows by session id (older ones are
/// summed into the total only).
pub const KEEP_ENDED: usize = 64;

/// How `serve` starts the live view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Not at all.
    Off,
    /// On this address; failing to listen is an error.
    Required(SocketAddr),
    /// On this address (the loopback default); failing to listen is a warning.
    BestEffort(SocketAddr),
}

impl Start {
    /// What a configuration asks for, with the `--foxglove` flag over it: the flag or
    /// `enabled = true` require the server; unset, it is on by default only on a
    /// loopback address (and a busy port then only warns); `enabled = false` is off.
    pub fn resolve(
        config: &FoxgloveConfig,
        flag: Option<SocketAddr>,
    ) -> Result<Start, DaemonError> {
        if let Some(addr) = flag {
            return Ok(Start::Required(addr));
        }
        if config.enabled == Some(false) {
            return Ok(Start::Off);
        }
        let addr: SocketAddr = config.bind.parse().map_err(|source| DaemonError::Address {
            key: "foxglove.bind",
            value: config.bind.clone(),
            source,
        })?;
        Ok(match config.enabled {
            Some(true) => Start::Required(addr),
            _ if addr.ip().is_loopback() => Start::BestEffort(addr),
            _ => {
                tracing::warn!(%addr, "foxglove.bind is not a loopback address: the Foxglove live view stays off unless [foxglove] enabled = true");
                Start::Off
            }
        })
    }

    /// What `Server::start` does for a configuration without the command line: only an
    /// explicit `enabled = true` starts it (in-process servers and tests stay off the
    /// default port).
    pub fn explicit(config: &FoxgloveConfig) -> Result<Start, DaemonError> {
        match config.enabled {
            Some(true) => Start::resolve(config, None),
            _ => Ok(Start::Off),
        }
    }
}

/// Figures of one session's live view.
#[derive(Debug, Default)]
pub struct Counters {
    /// Messages handed to the publisher.
    pub queued: AtomicU64,
    /// Messages dropped: the publisher's queue was full.
    pub dropped: AtomicU64,
    /// Messages given to the SDK while a client subscribed to their channel.
    pub published: AtomicU64,
}

/// What `/metrics` shows of the live view.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Figures {
    /// Clients connected now.
    pub clients: u64,
    /// Messages published, all sessions of this run.
    pub published: u64,
    /// Messages dropped, all sessions of this run.
    pub dropped: u64,
    /// Messages dropped, by session (running ones and the last [`KEEP_ENDED`] ended).
    pub dropped_by_session: BTreeMap<String, u64>,
}

/// The names and headers shared with the SDK's callbacks.
#[derive(Default)]
pub(crate) struct Registry {
    /// The session that holds the recording's own topic names, if any.
    bare: Mutex<Option<String>>,
    /// What a new subscriber of a channel is sent first (bytes, log time): the
    /// session's header on `/session`, every point so far on `/calibration/point`, every
    /// event on `/events` (at most [`REPLAY_MAX`]), so a view opened mid-session shows
    /// the whole session so far.
    replay: Mutex<HashMap<ChannelId, Replay>>,
    /// Sessions of this run, in start order, with their counters; `true` once ended.
    sessions: Mutex<Vec<(String, Arc<Counters>, bool)>>,
    /// Messages sent to a new subscriber from [`Registry::replay`] (published too: the
    /// subscriber receives them, though no session logged them at that moment).
    replayed: AtomicU64,
    /// Figures of sessions no longer listed.
    retired_published: AtomicU64,
    retired_dropped: AtomicU64,
}

impl Registry {
    /// The topic prefix of a new session: none if the recording's names are free.
    fn claim_prefix(&self, id: &str) -> String {
        let mut bare = crate::sync::lock(&self.bare, "foxglove bare channels");
        if bare.is_none() {
            *bare = Some(id.to_string());
            String::new()
        } else {
            format!("/sessions/{id}")
        }
    }

    /// A session's publisher ended: its names are free and its counters final.
    pub(crate) fn ended(&self, id: &str, channels: &[ChannelId]) {
        {
            let mut bare = crate::sync::lock(&self.bare, "foxglove bare channels");
            if bare.as_deref() == Some(id) {
                *bare = None;
            }
        }
        {
            let mut replay = crate::sync::lock(&self.replay, "foxglove replay");
            for ch in channels {
                replay.remove(ch);
            }
        }
        let mut s = crate::sync::lock(&self.sessions, "foxglove sessions");
        for e in s.iter_mut().filter(|e| e.0 == id) {
            e.2 = true;
        }
        let ended = s.iter().filter(|e| e.2).count();
        if ended > KEEP_ENDED {
            let mut drop = ended - KEEP_ENDED;
            s.retain(|(_, c, done)| {
                if *done && drop > 0 {
                    drop -= 1;
                    self.retired_published
                        .fetch_add(c.published.load(Ordering::Relaxed), Ordering::Relaxed);
                    self.retired_dropped
                        .fetch_add(c.dropped.load(Ordering::Relaxed), Ordering::Relaxed);
                    false
                } else {
                    true
                }
            });
        }
    }

    /// Keeps a message for the channel's new subscribers: the latest only (`latest`,
    /// the header), or each (up to [`REPLAY_MAX`]).
    pub(crate) fn keep(&self, channel: &Arc<RawChannel>, data: &[u8], log_time: u64, latest: bool) {
        let mut replay = crate::sync::lock(&self.replay, "foxglove replay");
        let r = replay.entry(channel.id()).or_insert_with(|| Replay {
            channel: channel.clone(),
            msgs: Vec::new(),
        });
        if latest {
            r.msgs.clear();
        }
        if r.msgs.len() < REPLAY_MAX {
            r.msgs.push((data.to_vec(), log_time));
        }
    }
}

/// The messages a channel's new subscribers get first.
#[derive(Clone)]
struct Replay {
    channel: Arc<RawChannel>,
    msgs: Vec<(Vec<u8>, u64)>,
}

/// Sends the replay of a channel to each client that subscribes to it.
struct Listener(Arc<Registry>);

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let replay = crate::sync::lock(&self.0.replay, "foxglove replay")
            .get(&channel.id())
            .cloned();
        // The SDK calls this after the subscription is in place, with no lock held. A
        // message logged between the two reaches the client twice (same log time, same
        // bytes); none is missed.
        if let Some(r) = replay {
            self.0
                .replayed
                .fetch_add(r.msgs.len() as u64, Ordering::Relaxed);
            for (data, log_time) in &r.msgs {
                r.channel.log_with_meta_to_sink(
                    data,
                    PartialMetadata::with_log_time(*log_time),
                    client.sink_id(),
                );
            }
        }
    }
}

/// The running live view.
pub struct Foxglove {
    ctx: Arc<Context>,
    addr: SocketAddr,
    handle: Mutex<Option<WebSocketServerHandle>>,
    registry: Arc<Registry>,
    queue: usize,
}

impl Foxglove {
    /// Listens on `bind` (port 0: any free port; [`Foxglove::addr`] tells which) in the
    /// current tokio runtime, with a context of its own.
    pub async fn start(bind: SocketAddr) -> Result<Arc<Foxglove>, DaemonError> {
        Foxglove::start_with(bind, QUEUE_CAPACITY).await
    }

    /// [`Foxglove::start`] with each session's queue of `queue` messages.
    pub async fn start_with(bind: SocketAddr, queue: usize) -> Result<Arc<Foxglove>, DaemonError> {
        let ctx = Context::new();
        let registry = Arc::new(Registry::default());
        let handle = ctx
            .websocket_server()
            .name(format!("stagecal {}", env!("CARGO_PKG_VERSION")))
            .bind(bind.ip().to_string(), bind.port())
            .message_backlog_size(CLIENT_BACKLOG)
            .listener(Arc::new(Listener(registry.clone())))
            .start()
            .await
            .map_err(|e| {
                crate::outcome::Unusable::new(
                    format!("foxglove: cannot listen on {bind} (foxglove.bind, --foxglove)"),
                    e,
                )
            })?;
        let addr = SocketAddr::new(bind.ip(), handle.port());
        Ok(Arc::new(Foxglove {
            ctx,
            addr,
            handle: Mutex::new(Some(handle)),
            registry,
            queue: queue.max(1),
        }))
    }

    /// The bound address (port 0 resolved).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The tap of a new session `id` (its topics are advertised once its header passes).
    pub fn open(&self, id: &str) -> std::io::Result<Arc<SessionTap>> {
        let prefix = self.registry.claim_prefix(id);
        let counters = Arc::new(Counters::default());
        crate::sync::lock(&self.registry.sessions, "foxglove sessions").push((
            id.to_string(),
            counters.clone(),
            false,
        ));
        let tap = SessionTap::spawn(
            id,
            prefix,
            self.ctx.clone(),
            self.registry.clone(),
            counters,
            self.queue,
        );
        if tap.is_err() {
            self.registry.ended(id, &[]);
        }
        tap
    }

    /// The live view's figures now.
    pub fn figures(&self) -> Figures {
        let mut f = Figures {
            clients: crate::sync::lock(&self.handle, "foxglove server")
                .as_ref()
                .map_or(0, |h| h.client_count() as u64),
            published: self.registry.retired_published.load(Ordering::Relaxed)
                + self.registry.replayed.load(Ordering::Relaxed),
            dropped: self.registry.retired_dropped.load(Ordering::Relaxed),
            ..Figures::default()
        };
        for (id, c, _) in crate::sync::lock(&self.registry.sessions, "foxglove sessions").iter() {
            let dropped = c.dropped.load(Ordering::Relaxed);
            f.published += c.published.load(Ordering::Relaxed);
            f.dropped += dropped;
            f.dropped_by_session.insert(id.clone(), dropped);
        }
        f
    }

    /// Stops the server (clients are disconnected) within `timeout`.
    pub async fn stop(&self, timeout: std::time::Duration) {
        let handle = crate::sync::lock(&self.handle, "foxglove server").take();
        if let Some(h) = handle {
            if tokio::time::timeout(timeout, h.stop().wait())
                .await
                .is_err()
            {
                tracing::warn!(
                    "foxglove: clients still connected at the shutdown timeout were dropped"
                );
            }
        }
    }
}
