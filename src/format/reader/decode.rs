//! One message to one [`Frame`]: the topic's schema checked once per channel, the
//! JSON or protobuf decoded, and a block's sample indices checked against its arrival
//! time (samples cannot arrive before they are taken, nor minutes after).

use super::{FrameReader, CLOCK_TOLERANCE, MAX_SAMPLE_RATE_HZ, SAMPLES_AHEAD_S, SAMPLES_LATE_S};
use crate::format::schemas::TopicKind;
use crate::format::{decode_json, FormatError};
use crate::model::{Frame, SampleBlock, Session};
use std::io::Read;

impl<R: Read> FrameReader<R> {
    fn check_channel(
        &mut self,
        channel: &mcap::Channel<'static>,
    ) -> Result<Option<TopicKind>, FormatError> {
        if let Some(k) = self.checked.get(&channel.id) {
            return Ok(*k);
        }
        let kind = TopicKind::parse(&channel.topic);
        if let Some(kind) = kind {
            let spec = kind.spec();
            let schema_err = |detail: String| FormatError::Schema {
                path: self.path.clone(),
                topic: channel.topic.clone(),
                detail,
            };
            if channel.message_encoding != spec.message_encoding {
                return Err(schema_err(format!(
                    "message encoding is {:?}, expected {:?}",
                    channel.message_encoding, spec.message_encoding
                )));
            }
            let schema = channel.schema.as_ref().ok_or_else(|| {
                schema_err(format!(
                    "no schema (expected {} as {})",
                    spec.schema_name, spec.schema_encoding
                ))
            })?;
            if schema.name != spec.schema_name || schema.encoding != spec.schema_encoding {
                return Err(schema_err(format!(
                    "unknown schema {} ({}), expected {} ({})",
                    schema.name, schema.encoding, spec.schema_name, spec.schema_encoding
                )));
            }
            if schema.data.is_empty() {
                return Err(schema_err(format!("schema {} is empty", schema.name)));
            }
            let stats = self.topics.entry(channel.topic.clone()).or_default();
            stats.message_encoding = channel.message_encoding.clone();
            stats.schema_name = schema.name.clone();
            stats.schema_encoding = schema.encoding.clone();
        }
        self.checked.insert(channel.id, kind);
        Ok(kind)
    }

    pub(super) fn decode(
        &mut self,
        msg: mcap::Message<'static>,
    ) -> Result<Option<Frame>, FormatError> {
        let Some(kind) = self.check_channel(&msg.channel)? else {
            return Ok(None);
        };
        let topic = &msg.channel.topic;
        let log_time = msg.log_time;
        let stats = self.topics.entry(topic.clone()).or_default();
        stats.messages += 1;
        let frame = match kind {
            TopicKind::Session => {
                let session: Session = decode_json(&self.path, topic, log_time, &msg.data)?;
                session.validate().map_err(|e| FormatError::Session {
                    path: self.path.clone(),
                    detail: format!(
                        "topic /session, log time {}: {e}",
                        crate::model::fmt_time_ns(log_time)
                    ),
                })?;
                Frame::Session { log_time, session }
            }
            TopicKind::Daq(n) => {
                let block = super::block::decode(&msg.data).map_err(|e| FormatError::Protobuf {
                    path: self.path.clone(),
                    topic: topic.clone(),
                    field: "(message)".into(),
                    log_time,
                    detail: e.to_string(),
                })?;
                if block.channel != n {
                    return Err(FormatError::Protobuf {
                        path: self.path.clone(),
                        topic: topic.clone(),
                        field: "channel".into(),
                        log_time,
                        detail: format!(
                            "the block says channel {}, its topic says {n}",
                            block.channel
                        ),
                    });
                }
                if !(block.sample_rate_hz.is_finite() && block.sample_rate_hz > 0.0) {
                    return Err(FormatError::Protobuf {
                        path: self.path.clone(),
                        topic: topic.clone(),
                        field: "sample_rate_hz".into(),
                        log_time,
                        detail: format!("must be a positive number, got {}", block.sample_rate_hz),
                    });
                }
                stats.samples += block.counts.len() as u64;
                Frame::Block {
                    log_time,
                    publish_time: msg.publish_time,
                    block,
                }
            }
            TopicKind::Command => Frame::Command {
                log_time,
                command: decode_json(&self.path, topic, log_time, &msg.data)?,
            },
            TopicKind::Events => Frame::Event {
                log_time,
                event: decode_json(&self.path, topic, log_time, &msg.data)?,
            },
            TopicKind::Preview | TopicKind::Point => Frame::Derived {
                log_time,
                topic: topic.clone(),
            },
        };
        Ok(Some(frame))
    }

    /// Checks a block's sample indices against its arrival time and returns the index
    /// after its last sample. Samples cannot arrive before they are taken (more than
    /// [`SAMPLES_AHEAD_S`] early), nor arrive more than [`SAMPLES_LATE_S`] after it: a
    /// `first_sample` or `log_time` outside those bounds is damage, not a gap (and a gap
    /// of centuries would make the aligner fill centuries of rows).
    pub(super) fn check_block_time(
        &self,
        log_time: u64,
        block: &SampleBlock,
    ) -> Result<u64, FormatError> {
        let err = |detail: String| FormatError::Protobuf {
            path: self.path.clone(),
            topic: TopicKind::Daq(block.channel).topic(),
            field: "first_sample".into(),
            log_time,
            detail,
        };
        let end = block
            .first_sample
            .checked_add(block.counts.len() as u64)
            .ok_or_else(|| {
                err(format!(
                    "{} + {} samples is past the largest sample index",
                    block.first_sample,
                    block.counts.len()
                ))
            })?;
        let Some((started, session_rate)) = self.clock else {
            return Ok(end);
        };
        // The session's rate, not the block's own claim; and no faster than format v1
        // allows, so a damaged rate cannot stretch the bound either.
        let rate = session_rate.min(MAX_SAMPLE_RATE_HZ);
        let arrived_s = (log_time as f64 - started as f64) * 1e-9;
        let (first_s, end_s) = (block.first_sample as f64 / rate, end as f64 / rate);
        if end_s > arrived_s.max(0.0) * (1.0 + CLOCK_TOLERANCE) + SAMPLES_AHEAD_S {
            return Err(err(format!(
                "the block ends at sample {end}, {end_s:.3} s after the session start at {rate} S/s, but it arrived {arrived_s:.3} s after the start"
            )));
        }
        if arrived_s - first_s * (1.0 + CLOCK_TOLERANCE) > SAMPLES_LATE_S {
            return Err(err(format!(
                "the block starts at sample {} ({first_s:.3} s after the session start at {rate} S/s) but arrived {arrived_s:.3} s after the start",
                block.first_sample
            )));
        }
        // A gap is samples lost in transport: they were taken while the log time ran. So
        // a channel may jump ahead of its own last block (or a channel's first block of
        // the others' frontier) by no more samples than the log time since allows.
        let (from, since) = match (
            self.next_sample.get(&block.channel),
            self.last_block_time.get(&block.channel),
        ) {
            (Some(&next), Some(&t)) => (next, t),
            _ => self.frontier,
        };
        let elapsed_s = log_time.saturating_sub(since) as f64 * 1e-9;
        let allowed = (elapsed_s * (1.0 + CLOCK_TOLERANCE) + SAMPLES_AHEAD_S) * rate;
        let jump = block.first_sample.saturating_sub(from);
        if jump as f64 > allowed {
            return Err(err(format!(
                "the block starts {jump} samples ({:.3} s at {rate} S/s) after sample {from}, but the log time advanced {elapsed_s:.3} s: damage, not a gap",
                jump as f64 / rate
            )));
        }
        Ok(end)
    }
}
