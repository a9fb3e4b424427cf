//! How the [`FrameReader`] words the `mcap` reader's errors: not an MCAP file, a
//! truncated file (how far it got), a record longer than the limit, other damage.

use super::{mcap_record_name, record_limit, FrameReader, MIN_RECORD_LIMIT};
use crate::format::FormatError;
use std::io::Read;
use std::sync::atomic::Ordering;

impl<R: Read> FrameReader<R> {
    pub(super) fn map_mcap_error(&self, err: mcap::McapError) -> FormatError {
        use mcap::McapError as E;
        let bytes = self.bytes.load(Ordering::Relaxed);
        match err {
            E::BadMagic if bytes <= 16 => FormatError::NotMcap {
                path: self.path.clone(),
                detail: "it does not start with the MCAP magic".into(),
            },
            E::UnexpectedEof | E::UnexpectedEoc if bytes == 0 => FormatError::NotMcap {
                path: self.path.clone(),
                detail: "the file is empty (0 bytes)".into(),
            },
            E::UnexpectedEof | E::UnexpectedEoc if bytes <= 8 => FormatError::NotMcap {
                path: self.path.clone(),
                detail: format!("only {bytes} bytes"),
            },
            E::UnexpectedEof | E::UnexpectedEoc | E::BadMagic => FormatError::Truncated {
                path: self.path.clone(),
                messages: self.messages,
                bytes,
                last_log_time: self.last_read,
                detail: err.to_string(),
            },
            E::Io(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => FormatError::Truncated {
                path: self.path.clone(),
                messages: self.messages,
                bytes,
                last_log_time: self.last_read,
                detail: e.to_string(),
            },
            E::Io(source) => FormatError::Io {
                path: self.path.clone(),
                source,
            },
            E::RecordTooLarge { opcode, len } => FormatError::Corrupt {
                path: self.path.clone(),
                messages: self.messages,
                bytes,
                detail: format!(
                    "a record (opcode {opcode:#04x}{}) read up to byte {bytes} claims {len} bytes, more than {}",
                    mcap_record_name(opcode),
                    self.limit_words()
                ),
            },
            E::ChunkTooLarge(len) => FormatError::Corrupt {
                path: self.path.clone(),
                messages: self.messages,
                bytes,
                detail: format!(
                    "a chunk read up to byte {bytes} claims {len} bytes of padding or compressed data, more than {}",
                    self.limit_words()
                ),
            },
            other => FormatError::Corrupt {
                path: self.path.clone(),
                messages: self.messages,
                bytes,
                detail: other.to_string(),
            },
        }
    }

    /// "the file's N bytes" or the fixed limit, for errors about claimed lengths.
    fn limit_words(&self) -> String {
        let limit = record_limit(self.len);
        match self.len {
            Some(n) if n >= MIN_RECORD_LIMIT && limit == n => format!("the file's {n} bytes"),
            Some(n) => format!("the limit of {limit} bytes for a record (the file has {n} bytes)"),
            None => format!("the limit of {limit} bytes for a record"),
        }
    }
}
