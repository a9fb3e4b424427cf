//! The live tap: an optional observer of every message a live session records, with the
//! recording's log time (the daemon's Foxglove view is one; see `daemon::foxglove`).
//!
//! Policy: the session thread never waits for a tap. [`Tap::wants`] is asked first (it
//! must be cheap and lock-free: an atomic load), so an unwatched topic costs no copy; a
//! wanted message is handed over by [`Tap::offer`], which must not block either (a tap
//! behind a bounded queue drops and counts what does not fit).
//!
//! A session without a recording is tapped all the same: the tap sees what the recording
//! *would* hold.

use crate::format::recorder::RecordMsg;
use crate::format::TopicKind;

/// An observer of a live session's recorded messages.
pub trait Tap: Send + Sync {
    /// True when a message of `kind` is wanted now. Called on the session thread for
    /// every message before it is copied: an atomic load at most, never a lock.
    fn wants(&self, kind: TopicKind) -> bool;
    /// Takes one wanted message. Must return at once (drop and count when full).
    fn offer(&self, msg: RecordMsg);
}

/// The topic a recorded message goes to (`None` for a chunk close).
pub fn kind_of(msg: &RecordMsg) -> Option<TopicKind> {
    Some(match msg {
        RecordMsg::Session { .. } => TopicKind::Session,
        RecordMsg::Block { block, .. } => TopicKind::Daq(block.channel),
        RecordMsg::Command { .. } => TopicKind::Command,
        RecordMsg::Event { .. } => TopicKind::Events,
        RecordMsg::Preview { .. } => TopicKind::Preview,
        RecordMsg::Point { .. } => TopicKind::Point,
        RecordMsg::Flush => return None,
    })
}

/// Offers a copy of `msg` to `tap` if it wants that topic.
pub fn offer(tap: &dyn Tap, msg: &RecordMsg) {
    if let Some(kind) = kind_of(msg) {
        if tap.wants(kind) {
            tap.offer(msg.clone());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Preview, SampleBlock};
    use std::sync::Mutex;

    struct OnlyPreview(Mutex<Vec<RecordMsg>>);

    impl Tap for OnlyPreview {
        fn wants(&self, kind: TopicKind) -> bool {
            kind == TopicKind::Preview
        }
        fn offer(&self, msg: RecordMsg) {
            crate::sync::lock(&self.0, "test tap").push(msg);
        }
    }

    #[test]
    fn only_wanted_topics_are_offered() {
        let tap = OnlyPreview(Mutex::new(Vec::new()));
        let block = RecordMsg::Block {
            log_time: 1,
            publish_time: 1,
            block: SampleBlock {
                channel: 2,
                first_sample: 0,
                sample_rate_hz: 5120.0,
                counts: vec![1, 2, 3],
            },
        };
        assert_eq!(kind_of(&block), Some(TopicKind::Daq(2)));
        offer(&tap, &block);
        offer(&tap, &RecordMsg::Flush);
        offer(
            &tap,
            &RecordMsg::Preview {
                log_time: 7,
                preview: Preview::default(),
            },
        );
        let got = crate::sync::lock(&tap.0, "test tap");
        assert_eq!(got.len(), 1);
        assert!(matches!(got[0], RecordMsg::Preview { log_time: 7, .. }));
    }
}
