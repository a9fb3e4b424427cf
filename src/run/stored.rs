//! The one rule by which a stored run stands for its recording, for every reader of
//! the store (the daemon's recording routes, recovery, the nightly collector): the
//! row of a file of the same size and modification time, holding a run report that
//! says how complete the run is and what measured it. Anything else is analysed
//! again (and stored again): an old row without coverage or identity would print a
//! report that cannot say whether its run is whole.

use crate::report::RunReport;
use crate::store::{RunRow, Store, StoreError};
use std::path::Path;

/// What the store keys a recording's run by: its file's size and modification time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileStamp {
    /// Bytes.
    pub size: u64,
    /// Modification time, ns since the Unix epoch (0 when the system has none).
    pub mtime_ns: u64,
}

impl FileStamp {
    /// The stamp of a file's metadata.
    pub fn of(meta: &std::fs::Metadata) -> FileStamp {
        FileStamp {
            size: meta.len(),
            mtime_ns: crate::datadir::inputs::mtime_ns(meta),
        }
    }

    /// The stamp of the file at `path` (its own metadata: a link is not followed by
    /// the callers, which refuse links before they get here).
    pub fn read(path: &Path) -> std::io::Result<FileStamp> {
        Ok(FileStamp::of(&std::fs::metadata(path)?))
    }
}

/// Why a stored row could not stand for its recording although it names it.
#[derive(Debug, thiserror::Error)]
pub enum StoredError {
    /// The store could not be read.
    #[error("the stored run cannot be read")]
    Store(#[from] StoreError),
    /// The row holds no run report this version reads.
    #[error("the stored run is not a run report")]
    NotARun(#[source] serde_json::Error),
}

/// The stored run of `recording` when it stands for the file `stamp` describes;
/// `Ok(None)` when there is none (never analysed, another file by that name, or a row
/// from before runs carried their coverage and identity).
pub fn lookup(
    store: &Store,
    recording: &str,
    stamp: FileStamp,
) -> Result<Option<RunReport>, StoredError> {
    let Some(row) = store.get_run(recording)? else {
        return Ok(None);
    };
    if row.file_size != stamp.size || row.file_mtime_ns != stamp.mtime_ns {
        return Ok(None);
    }
    let run: RunReport = serde_json::from_str(&row.report_json).map_err(StoredError::NotARun)?;
    Ok((run.coverage.is_some() && run.identity.is_some()).then_some(run))
}

/// The row that stores `run` as the analysis of `recording` (the file `stamp`
/// describes), made at `analyzed_ns`.
pub fn row(recording: &str, stamp: FileStamp, analyzed_ns: u64, run: &RunReport) -> RunRow {
    let started = run.identity.as_ref().map_or(0, |i| i.started_ns);
    RunRow::from_run(
        recording,
        started,
        stamp.size,
        stamp.mtime_ns,
        analyzed_ns,
        run,
    )
}
