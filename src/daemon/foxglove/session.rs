//! One session's live view: its [`SessionTap`] (what the session thread calls) and the
//! publisher thread behind it, which owns the session's Foxglove channels.
//!
//! The tap never waits: [`Tap::wants`] is an atomic load (is anyone subscribed to that
//! channel? the raw `/daq/aiN` blocks cost nothing unwatched; the header, points and
//! events are always taken, for late subscribers), [`Tap::offer`] a
//! `try_send` into a bounded queue that drops and counts when full. The publisher turns
//! each message into the very bytes the recorder writes ([`encode`]) and logs it with the
//! recording's log time. Its channels are advertised when the session's header passes,
//! one per topic of the recording (`/daq/aiN` for each channel of the header), and
//! closed (unadvertised) when the session ends.

use super::{Counters, Registry};
use crate::format::recorder::RecordMsg;
use crate::format::schemas::DAQ_CHANNELS;
use crate::format::TopicKind;
use crate::pipeline::tap::{kind_of, Tap};
use foxglove::{Context, PartialMetadata, RawChannel, Schema};
use prost::Message as _;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

/// The fixed topics, then `/daq/ai0` … `/daq/ai4`.
const SLOTS: usize = 5 + DAQ_CHANNELS as usize;

fn slot(kind: TopicKind) -> Option<usize> {
    match kind {
        TopicKind::Session => Some(0),
        TopicKind::Command => Some(1),
        TopicKind::Preview => Some(2),
        TopicKind::Point => Some(3),
        TopicKind::Events => Some(4),
        TopicKind::Daq(n) if n < DAQ_CHANNELS => Some(5 + n as usize),
        TopicKind::Daq(_) => None,
    }
}

/// A session's channels, set by its publisher, read (lock-free) by its tap.
#[derive(Default)]
struct Channels {
    slots: [OnceLock<Arc<RawChannel>>; SLOTS],
}

impl Channels {
    fn get(&self, kind: TopicKind) -> Option<&Arc<RawChannel>> {
        slot(kind).and_then(|i| self.slots[i].get())
    }
}

/// The serialized message of a recorded one, as the recorder writes it (JSON for the
/// JSON topics, protobuf for `/daq/aiN`), into `buf`; its topic and log time.
/// `None` for a chunk close.
pub fn encode(msg: &RecordMsg, buf: &mut Vec<u8>) -> Option<(TopicKind, u64)> {
    buf.clear();
    let kind = kind_of(msg)?;
    // Serializing these plain structs into a Vec cannot fail (no maps with non-string
    // keys, no I/O); the recorder relies on the same.
    let log_time = match msg {
        RecordMsg::Session { log_time, session } => {
            serde_json::to_writer(&mut *buf, &**session).ok()?;
            *log_time
        }
        RecordMsg::Block {
            log_time, block, ..
        } => {
            buf.reserve(block.encoded_len());
            block.encode(buf).ok()?;
            *log_time
        }
        RecordMsg::Command { log_time, command } => {
            serde_json::to_writer(&mut *buf, command).ok()?;
            *log_time
        }
        RecordMsg::Event { log_time, event } => {
            serde_json::to_writer(&mut *buf, event).ok()?;
            *log_time
        }
        RecordMsg::Preview { log_time, preview } => {
            serde_json::to_writer(&mut *buf, preview).ok()?;
            *log_time
        }
        RecordMsg::Point { log_time, point } => {
            serde_json::to_writer(&mut *buf, point).ok()?;
            *log_time
        }
        RecordMsg::Flush => return None,
    };
    Some((kind, log_time))
}

/// The topics whose messages new subscribers get first (few, and what a late view
/// needs to be complete).
fn replayed(kind: TopicKind) -> bool {
    matches!(
        kind,
        TopicKind::Session | TopicKind::Point | TopicKind::Events
    )
}

/// What a live session calls: see the module documentation.
pub struct SessionTap {
    id: String,
    prefix: String,
    tx: flume::Sender<RecordMsg>,
    channels: Arc<Channels>,
    counters: Arc<Counters>,
    ended: Arc<AtomicBool>,
}

impl SessionTap {
    pub(super) fn spawn(
        id: &str,
        prefix: String,
        ctx: Arc<Context>,
        registry: Arc<Registry>,
        counters: Arc<Counters>,
        queue: usize,
    ) -> std::io::Result<Arc<SessionTap>> {
        let (tx, rx) = flume::bounded(queue);
        let channels = Arc::new(Channels::default());
        let ended = Arc::new(AtomicBool::new(false));
        let publisher = Publisher {
            id: id.to_string(),
            prefix: prefix.clone(),
            ctx,
            registry,
            channels: channels.clone(),
            counters: counters.clone(),
            ended: ended.clone(),
        };
        std::thread::Builder::new()
            .name(format!("foxglove-{id}"))
            .spawn(move || publisher.run(&rx))?;
        Ok(Arc::new(SessionTap {
            id: id.to_string(),
            prefix,
            tx,
            channels,
            counters,
            ended,
        }))
    }

    /// The session's id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The name this session's `kind` topic is published under.
    pub fn topic(&self, kind: TopicKind) -> String {
        format!("{}{}", self.prefix, kind.topic())
    }

    /// Its counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The session has ended: the publisher sends what is queued, then closes the
    /// session's channels.
    pub fn end(&self) {
        self.ended.store(true, Ordering::Release);
    }
}

impl Tap for SessionTap {
    fn wants(&self, kind: TopicKind) -> bool {
        // The header, points and events always (they are kept for later subscribers);
        // the rest only while a client subscribes to its channel.
        replayed(kind) || self.channels.get(kind).is_some_and(|c| c.has_sinks())
    }

    fn offer(&self, msg: RecordMsg) {
        match self.tx.try_send(msg) {
            Ok(()) => self.counters.queued.fetch_add(1, Ordering::Relaxed),
            Err(_) => self.counters.dropped.fetch_add(1, Ordering::Relaxed),
        };
    }
}

impl Drop for SessionTap {
    fn drop(&mut self) {
        self.end();
    }
}

struct Publisher {
    id: String,
    prefix: String,
    ctx: Arc<Context>,
    registry: Arc<Registry>,
    channels: Arc<Channels>,
    counters: Arc<Counters>,
    ended: Arc<AtomicBool>,
}

impl Publisher {
    fn run(self, rx: &flume::Receiver<RecordMsg>) {
        let mut buf = Vec::new();
        loop {
            match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(msg) => self.one(&msg, &mut buf),
                // Only an empty queue times out: what was queued before the end is sent.
                Err(flume::RecvTimeoutError::Timeout) if self.ended.load(Ordering::Acquire) => {
                    break
                }
                Err(flume::RecvTimeoutError::Timeout) => {}
                Err(flume::RecvTimeoutError::Disconnected) => break,
            }
        }
        let mut closed = Vec::new();
        for c in self.channels.slots.iter().filter_map(OnceLock::get) {
            closed.push(c.id());
            c.close();
        }
        self.registry.ended(&self.id, &closed);
        tracing::debug!(session = %self.id, "foxglove: the session's channels are closed");
    }

    fn one(&self, msg: &RecordMsg, buf: &mut Vec<u8>) {
        if let RecordMsg::Session { session, .. } = msg {
            self.advertise(session.channels.iter().map(|c| c.channel));
        }
        let Some((kind, log_time)) = encode(msg, buf) else {
            return;
        };
        let Some(channel) = self.channels.get(kind) else {
            return;
        };
        // Kept for later subscribers before it is logged: one subscribing in between
        // gets it twice rather than never.
        if replayed(kind) {
            self.registry
                .keep(channel, buf, log_time, kind == TopicKind::Session);
        }
        if channel.has_sinks() {
            channel.log_with_meta(buf, PartialMetadata::with_log_time(log_time));
            self.counters.published.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Creates (advertises) the session's channels not yet created.
    fn advertise(&self, daq: impl Iterator<Item = u32>) {
        let fixed = [
            TopicKind::Session,
            TopicKind::Command,
            TopicKind::Preview,
            TopicKind::Point,
            TopicKind::Events,
        ];
        for kind in fixed.into_iter().chain(daq.map(TopicKind::Daq)) {
            let Some(i) = slot(kind) else {
                tracing::warn!(session = %self.id, topic = %kind.topic(), "foxglove: the device has no such input; its blocks are not published");
                continue;
            };
            if self.channels.slots[i].get().is_some() {
                continue;
            }
            let spec = kind.spec();
            let topic = format!("{}{}", self.prefix, kind.topic());
            let made = self
                .ctx
                .channel_builder(topic.clone())
                .message_encoding(spec.message_encoding)
                .schema(Schema::new(
                    spec.schema_name,
                    spec.schema_encoding,
                    spec.schema_data,
                ))
                .metadata(BTreeMap::from([(
                    "session_id".to_string(),
                    self.id.clone(),
                )]))
                .build_raw();
            match made {
                Ok(c) => {
                    let _ = self.channels.slots[i].set(c);
                }
                Err(e) => {
                    tracing::warn!(session = %self.id, %topic, error = %e, "foxglove: cannot create the channel; it is not published");
                }
            }
        }
    }
}
