//! The recording format v1: schema registry, encode/decode of each topic, the MCAP
//! writer (and the recorder thread that owns it), the streaming reader, and recovery
//! of truncated files.
//!
//! This module owns the bytes on disk. It knows nothing of alignment or statistics;
//! it must not read clocks except for the recorder's flush cadence.

pub mod info;
pub mod proto;
pub mod reader;
pub mod recorder;
pub mod recover;
pub mod schemas;
pub mod summary;
pub mod writer;

pub use reader::{decode_workers, FrameReader, Gap};
pub use recorder::{Recorder, RecorderConfig, RecorderSummary};
pub use schemas::TopicKind;
pub use writer::{RecordingWriter, WriteSummary};

use crate::model::fmt_time_ns;

/// The MCAP profile of every stagecal recording.
pub const PROFILE: &str = "stagecal";

/// The MCAP library string: `stagecal/<crate version>`.
pub fn library_string() -> String {
    format!("stagecal/{}", env!("CARGO_PKG_VERSION"))
}

/// What can go wrong reading or writing a recording. Every variant names where.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("{path}: not an MCAP file ({detail})")]
    NotMcap {
        /// The file.
        path: String,
        /// What was found instead.
        detail: String,
    },
    /// The file ends before its end: every complete chunk was read.
    #[error(
        "{path}: truncated recording: read {messages} messages up to log time {}, {bytes} bytes into the file; the rest is lost ({detail})",
        last_log_time.map(fmt_time_ns).unwrap_or_else(|| "(none)".into())
    )]
    Truncated {
        /// The file.
        path: String,
        /// Messages read before the end.
        messages: u64,
        /// Bytes of the file consumed before the error.
        bytes: u64,
        /// Log time of the last message read.
        last_log_time: Option<u64>,
        /// The reader's own words.
        detail: String,
    },
    /// The summary section after the data end record is damaged: every message was
    /// read (a warning, not a partial run).
    #[error("{path}: its summary section is damaged: {detail}; the data section was read whole, in file order")]
    SummaryDamaged {
        /// The file.
        path: String,
        /// What is wrong there.
        detail: String,
    },
    /// The file is damaged in the middle (bad CRC, bad record).
    #[error("{path}: damaged recording after {messages} messages, {bytes} bytes into the file: {detail}")]
    Corrupt {
        /// The file.
        path: String,
        /// Messages read before the damage.
        messages: u64,
        /// Bytes of the file consumed before the error.
        bytes: u64,
        /// The reader's own words.
        detail: String,
    },
    /// A topic of format v1 has no schema, or the wrong one.
    #[error("{path}: topic {topic}: {detail}")]
    Schema {
        /// The file.
        path: String,
        /// The topic.
        topic: String,
        /// What is wrong.
        detail: String,
    },
    /// A JSON message could not be decoded.
    #[error("{path}: topic {topic}, field {field}, log time {}: {detail}", fmt_time_ns(*log_time))]
    Json {
        /// The file.
        path: String,
        /// The topic.
        topic: String,
        /// The field concerned (`(message)` when the whole message is malformed).
        field: String,
        /// The message's log time, ns.
        log_time: u64,
        /// What is wrong.
        detail: String,
    },
    /// A protobuf message could not be decoded, or contradicts its topic.
    #[error("{path}: topic {topic}, field {field}, log time {}: {detail}", fmt_time_ns(*log_time))]
    Protobuf {
        /// The file.
        path: String,
        /// The topic.
        topic: String,
        /// The field concerned.
        field: String,
        /// The message's log time, ns.
        log_time: u64,
        /// What is wrong.
        detail: String,
    },
    /// A block's `first_sample` is smaller than the end of the previous block.
    #[error(
        "{path}: topic {topic}, field first_sample, log time {}: goes backwards: expected {expected}, got {got}",
        fmt_time_ns(*log_time)
    )]
    Backwards {
        /// The file.
        path: String,
        /// The topic.
        topic: String,
        /// The message's log time, ns.
        log_time: u64,
        /// The next sample index the previous block implied.
        expected: u64,
        /// The block's `first_sample`.
        got: u64,
    },
    /// Messages out of log-time order by more than the streaming reader can restore
    /// ([`reader::REORDER_WINDOW`] messages), in a file read without chunk indexes (or
    /// whose index lies about its chunks' times). Not partial: what was read so far may
    /// miss earlier messages still to come, so nothing of it is reported.
    #[error(
        "{path}: a message at log time {} comes after one at {}, {} messages read: {}",
        fmt_time_ns(*log_time),
        fmt_time_ns(*after),
        messages,
        if *indexed {
            "its chunk index gives wrong times for its chunks"
        } else {
            "messages more out of order than a file without chunk indexes can be read in (at most 256 messages); \
             the file needs a summary with chunk indexes (rewrite it with an MCAP writer that writes one)"
        }
    )]
    Disorder {
        /// The file.
        path: String,
        /// The message's log time, ns.
        log_time: u64,
        /// The latest log time already read, ns.
        after: u64,
        /// Messages read.
        messages: u64,
        /// True when the file was read through its chunk indexes.
        indexed: bool,
    },
    /// The recording does not begin with exactly one `/session`.
    #[error("{path}: {detail}")]
    Session {
        /// The file.
        path: String,
        /// What is wrong.
        detail: String,
    },
    /// The recording has no messages at all.
    #[error("{path}: the recording is empty (no messages)")]
    Empty {
        /// The file.
        path: String,
    },
    /// The MCAP writer failed.
    #[error("{path}: writing the recording failed: {source}")]
    Write {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: mcap::McapError,
    },
    /// The recorder thread is gone (it failed earlier or was stopped).
    #[error("{path}: the recorder has stopped")]
    RecorderGone {
        /// The file.
        path: String,
    },
    /// Reading stopped for a signal the command watches (`outcome::watch_signals`).
    #[error("{path}: {source}")]
    Interrupted {
        /// The file.
        path: String,
        /// The signal.
        #[source]
        source: crate::outcome::Interrupted,
    },
    /// `recover`'s output is its input (the same file by device and inode).
    #[error("{output}: is the input {input} itself (the same file); recover never writes over its input: give another output")]
    SameFile {
        /// The input path.
        input: String,
        /// The output path.
        output: String,
    },
}

impl FormatError {
    /// True for errors after which the frames read so far are still valid (truncated
    /// or damaged files): the caller may report on them with a warning.
    pub fn is_partial(&self) -> bool {
        matches!(
            self,
            FormatError::Truncated { .. }
                | FormatError::Corrupt { .. }
                | FormatError::Backwards { .. }
        )
    }

    /// True for damage in the summary section only: the frames read are the whole
    /// file's; the caller says it and goes on.
    pub fn is_summary_damage(&self) -> bool {
        matches!(self, FormatError::SummaryDamaged { .. })
    }

    /// True for an error in one message (malformed JSON or protobuf): the reader skips
    /// that message and goes on.
    pub fn is_message_error(&self) -> bool {
        matches!(
            self,
            FormatError::Json { .. } | FormatError::Protobuf { .. }
        )
    }
}

/// Extracts the field name from a serde_json error message ("missing field `axis`",
/// "unknown variant `left`, expected ..." carries no field; the caller falls back).
pub(crate) fn json_field(err: &serde_json::Error) -> Option<String> {
    let msg = err.to_string();
    let start = msg.find("field `")? + "field `".len();
    let end = msg[start..].find('`')? + start;
    Some(msg[start..end].to_string())
}

/// Decodes one JSON message, naming the field that is wrong.
pub(crate) fn decode_json<T: serde::de::DeserializeOwned>(
    path: &str,
    topic: &str,
    log_time: u64,
    data: &[u8],
) -> Result<T, FormatError> {
    let json_err = |field: String, detail: String| FormatError::Json {
        path: path.to_string(),
        topic: topic.to_string(),
        field,
        log_time,
        detail,
    };
    // Every message of format v1 is a JSON object (serde would also take an array).
    if data.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
        return Err(json_err(
            "(message)".to_string(),
            "the message is not a JSON object".to_string(),
        ));
    }
    let mut de = serde_json::Deserializer::from_slice(data);
    let res: Result<T, _> = serde_path_to_error::deserialize(&mut de);
    match res {
        Ok(v) => {
            de.end()
                .map_err(|e| json_err("(message)".to_string(), e.to_string()))?;
            Ok(v)
        }
        Err(err) => {
            let at = err.path().to_string();
            let inner = err.into_inner();
            let field = match (json_field(&inner), at.as_str()) {
                (Some(f), "." | "" | "?") => f,
                (Some(f), p) => format!("{p}.{f}"),
                (None, "." | "" | "?") => "(message)".to_string(),
                (None, p) => p.to_string(),
            };
            Err(json_err(field, inner.to_string()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ScrewCommand;

    fn err_field(json: &str) -> String {
        match decode_json::<ScrewCommand>("f.mcap", "/screw/command", 5, json.as_bytes()) {
            Err(FormatError::Json { field, .. }) => field,
            other => panic!("expected a JSON error, got {other:?}"),
        }
    }

    #[test]
    fn json_errors_name_the_field() {
        assert_eq!(
            err_field(r#"{"command_id":1,"axis":"x","direction":"up"}"#),
            "target_deg"
        );
        assert_eq!(
            err_field(r#"{"command_id":1,"axis":"x","target_deg":"ten","direction":"up"}"#),
            "target_deg"
        );
        assert_eq!(
            err_field(r#"{"command_id":1,"axis":"w","target_deg":1.0,"direction":"up"}"#),
            "axis"
        );
        assert_eq!(err_field(r#"{"command_id":1,"#), "(message)");
        assert_eq!(err_field(r#"[1,2]"#), "(message)");
    }

    #[test]
    fn unknown_json_fields_are_ignored() {
        let c: ScrewCommand = decode_json(
            "f",
            "/screw/command",
            0,
            br#"{"command_id":1,"axis":"x","target_deg":1.5,"direction":"down","cycle":2,"operator":"ana"}"#,
        )
        .unwrap();
        assert_eq!(c.cycle, 2);
    }
}
