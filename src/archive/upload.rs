//! The station's uploader: a thread that sends each final recording of the recordings
//! directory to the archive with its report, verifies it, and keeps trying while the
//! object store is unreachable; and, with `keep_local_days`, removes local copies whose
//! upload verified once they are old enough.
//!
//! The queue is the station database's `uploads` table ([`crate::store::Store`]'s
//! upload queue), so an upload refused by a store that is down is tried again after a
//! restart or `kill -9`, oldest first. An upload is done only once the archive returned
//! the bytes sent ([`super::Archive::upload_file`]); before a local copy is removed,
//! the file must still have the size and time that verified, and the archive must
//! still return those bytes, read back whole (else the recording is kept and queued
//! again). Only a final recording goes (no writer holds it, it ends with its summary),
//! and never over a different object already at its key.

use super::{digest_file, Archive, ArchiveError, ArchiveUrl};
use crate::store::{StationId, Store, Verified};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Retries back off as the forwarder's do, from 0.25 s to 30 s.
pub use crate::store::forward::{BACKOFF_FIRST, BACKOFF_MOST};

/// How often an empty queue is looked at again.
pub const IDLE: Duration = Duration::from_millis(250);

/// How often the local copies are looked at for removal.
pub const PRUNE_EVERY: Duration = Duration::from_secs(5);

/// What the uploader has done and where it stands.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct UploadStatus {
    /// The archive.
    pub target: String,
    /// Whether the last request reached the archive.
    pub connected: bool,
    /// Why the last attempt failed (`None` once one succeeds).
    pub last_error: Option<String>,
    /// Recordings uploaded and verified since the start.
    pub uploaded: u64,
    /// Attempts that failed since the start.
    pub failures: u64,
    /// Local copies removed since the start (`keep_local_days`).
    pub removed: u64,
    /// Recordings that left the recordings directory before their upload, since the
    /// start (nothing was left to send: they are not in the archive).
    pub gone: u64,
    /// When the upload under way began (`None`: none is).
    pub busy_since: Option<Instant>,
}

/// How long one upload may go on before `/healthz` says the archive stalls (a
/// request's own limit is two minutes).
pub const STALL: Duration = Duration::from_secs(30);

impl UploadStatus {
    /// Whether the upload under way has gone on for longer than [`STALL`].
    pub fn stalled(&self) -> bool {
        self.busy_since.is_some_and(|t| t.elapsed() > STALL)
    }

    /// What is wrong with the archive now, for `/healthz` and `/metrics`: the last
    /// attempt's error, or an upload under way for longer than [`STALL`].
    pub fn problem(&self) -> Option<String> {
        if let Some(e) = &self.last_error {
            return Some(e.clone());
        }
        self.busy_since
            .map(|t| t.elapsed())
            .filter(|d| *d > STALL)
            .map(|d| {
                format!(
                    "an upload to the archive has gone on for {:.0} s (the archive may not be answering)",
                    d.as_secs_f64()
                )
            })
    }
}

/// The report JSON of a recording the station's database has no run of (one that was
/// in the recordings directory before the archive was set, or whose session failed):
/// the daemon analyses it as its recordings route does. `None`: it cannot be analysed,
/// and goes alone.
pub type ReportOf = Box<dyn Fn(&str) -> Option<String> + Send>;

/// What the uploader needs.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The archive.
    pub url: ArchiveUrl,
    /// The station (the objects' folder).
    pub station: StationId,
    /// The recordings directory.
    pub recordings_dir: PathBuf,
    /// How long a verified recording stays local (`None`: for ever).
    pub keep_local: Option<Duration>,
}

/// The running uploader. Dropping it ends the thread at its next wait, without waiting
/// for it (an upload under way on a store that stopped answering ends at its request
/// limit); what is still queued stays queued for the next start.
pub struct Uploader {
    status: Arc<Mutex<UploadStatus>>,
    _stop: flume::Sender<()>,
}

impl std::fmt::Debug for Uploader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Uploader")
            .field("status", &self.status())
            .finish()
    }
}

impl Uploader {
    /// Queues every recording of the recordings directory not yet queued (a recording
    /// finished before the archive was set, or whose queueing a crash cut short; call
    /// it before any session starts, once recovery made every file final), then starts
    /// the thread.
    pub fn start(
        store: Arc<Store>,
        plan: Plan,
        report_of: ReportOf,
    ) -> Result<Uploader, ArchiveError> {
        let archive = Archive::open(&plan.url)?;
        queue_directory(&store, &plan.recordings_dir)?;
        let status = Arc::new(Mutex::new(UploadStatus {
            target: plan.url.to_string(),
            ..Default::default()
        }));
        let (stop, stopped) = flume::bounded(1);
        let shared = status.clone();
        let rt = super::runtime()?;
        std::thread::Builder::new()
            .name("stagecal-upload".into())
            .spawn(move || run(&rt, &archive, &store, &plan, &report_of, &shared, &stopped))
            .map_err(ArchiveError::Runtime)?;
        Ok(Uploader {
            status,
            _stop: stop,
        })
    }

    /// A copy of the status.
    pub fn status(&self) -> UploadStatus {
        crate::sync::lock(&self.status, "upload status").clone()
    }

    /// A copy of the status, with what `read` finds under the same hold of its lock.
    /// Every store change that a count of the status counts is made under that lock,
    /// so the counts and what `read` finds in the store are of one moment: an entry
    /// is either still queued or counted, never neither or both.
    pub fn status_with<T>(&self, read: impl FnOnce() -> T) -> (UploadStatus, T) {
        let s = crate::sync::lock(&self.status, "upload status");
        let found = read();
        (s.clone(), found)
    }
}

/// Queues each own regular `*.mcap` file of `dir` (links and special files are not
/// the daemon's recordings).
pub fn queue_directory(store: &Store, dir: &std::path::Path) -> Result<usize, ArchiveError> {
    let io = |source| ArchiveError::Io {
        path: dir.display().to_string(),
        source,
    };
    let mut names: Vec<(u64, String)> = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io)? {
        let p = e.map_err(io)?.path();
        if p.extension().is_none_or(|x| x != "mcap") || !crate::datadir::inputs::is_own_regular(&p)
        {
            continue;
        }
        let (Some(name), Ok(meta)) = (p.file_name(), std::fs::metadata(&p)) else {
            continue;
        };
        let name = name.to_string_lossy().into_owned();
        // One already in the queue (pending or done) is not read again: a start with
        // years of recordings reads only the new ones' summaries.
        if store.upload(&name).map_err(store_err)?.is_some() || !is_final(&p) {
            continue;
        }
        names.push((crate::datadir::inputs::mtime_ns(&meta), name));
    }
    // Oldest first, as they were written.
    names.sort();
    let mut n = 0;
    for (mtime, name) in names {
        if store.queue_upload(&name, mtime).map_err(store_err)? {
            n += 1;
        }
    }
    Ok(n)
}

/// A recording no writer holds that ends with its summary: one the archive may take
/// (one a crash or a full disk cut short waits for recovery, which makes it whole).
pub fn is_final(path: &std::path::Path) -> bool {
    !crate::datadir::held_by_writer(path)
        && matches!(crate::format::summary::read_summary(path), Ok(Some(_)))
}

fn store_err(e: crate::store::StoreError) -> ArchiveError {
    ArchiveError::Io {
        path: "the station's database".into(),
        source: std::io::Error::other(e),
    }
}

/// One step's result.
enum Step {
    /// A recording went.
    Done,
    /// A recording was found gone: nothing to send.
    Gone,
    /// The oldest could not go yet (a writer holds it) or is no complete recording
    /// (out of the queue until recovered); the next is tried.
    Deferred,
    /// Nothing waits.
    Empty,
}

fn run(
    rt: &tokio::runtime::Runtime,
    archive: &Archive,
    store: &Store,
    plan: &Plan,
    report_of: &ReportOf,
    status: &Mutex<UploadStatus>,
    stopped: &flume::Receiver<()>,
) {
    let mut backoff = BACKOFF_FIRST;
    let mut pruned: Option<Instant> = None;
    loop {
        crate::sync::lock(status, "upload status").busy_since = Some(Instant::now());
        let result = rt.block_on(step(archive, store, plan, report_of, status));
        crate::sync::lock(status, "upload status").busy_since = None;
        let wait = match result {
            Ok(step) => {
                let mut s = crate::sync::lock(status, "upload status");
                if let Some(e) = s.last_error.take() {
                    tracing::info!(archive = %s.target, was = %e, "the archive answers again");
                }
                s.connected = true;
                backoff = BACKOFF_FIRST;
                match step {
                    Step::Done => {
                        // A copy that just verified may be due for removal already.
                        pruned = None;
                        Duration::ZERO
                    }
                    Step::Gone => Duration::ZERO,
                    Step::Deferred => IDLE,
                    Step::Empty => {
                        drop(s);
                        if plan.keep_local.is_some()
                            && pruned.is_none_or(|t| t.elapsed() >= PRUNE_EVERY)
                        {
                            pruned = Some(Instant::now());
                            prune(rt, archive, store, plan, status);
                        }
                        IDLE
                    }
                }
            }
            Err(why) => {
                let mut s = crate::sync::lock(status, "upload status");
                if s.last_error.is_none() {
                    tracing::warn!(archive = %s.target, error = %why, "an upload to the archive failed; the recording stays queued and is tried again");
                }
                s.connected = !matches!(why, Failure::Unreachable(_));
                s.last_error = Some(why.to_string());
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

/// Why a step failed.
#[derive(Debug, thiserror::Error)]
enum Failure {
    /// The archive refused or could not be reached.
    #[error("{0}")]
    Unreachable(String),
    /// The station's side (its database, the file).
    #[error("{0}")]
    Local(String),
}

/// Runs the store change `write` and counts it in `status` under one hold of the
/// status lock, under which [`Uploader::status_with`] reads the queue: `/healthz`
/// never shows an upload neither queued nor counted, nor both.
fn counted<E>(
    status: &Mutex<UploadStatus>,
    counter: impl FnOnce(&mut UploadStatus) -> &mut u64,
    write: impl FnOnce() -> Result<(), E>,
) -> Result<(), E> {
    let mut s = crate::sync::lock(status, "upload status");
    write()?;
    *counter(&mut s) += 1;
    Ok(())
}

/// The oldest pending upload: the recording, then its report beside it, each read back.
async fn step(
    archive: &Archive,
    store: &Store,
    plan: &Plan,
    report_of: &ReportOf,
    status: &Mutex<UploadStatus>,
) -> Result<Step, Failure> {
    let local_err = |e: crate::store::StoreError| Failure::Local(crate::outcome::sentence(&e));
    let Some(up) = store.next_upload().map_err(local_err)? else {
        return Ok(Step::Empty);
    };
    let name = up.recording.clone();
    let path = plan.recordings_dir.join(&name);
    if !crate::datadir::inputs::is_own_regular(&path) {
        // Nothing to send: deleted (or replaced by a link) before it was uploaded.
        tracing::error!(recording = %name, "the recording left the recordings directory before its upload; it is not in the archive");
        counted(
            status,
            |s| &mut s.gone,
            || store.upload_gone(&name, crate::clock::now_ns()),
        )
        .map_err(local_err)?;
        return Ok(Step::Gone);
    }
    if crate::datadir::held_by_writer(&path) {
        // Still being written (a session, `stagecal acquire`): not yet.
        store
            .upload_later(
                &name,
                crate::clock::now_ns(),
                "a writer holds the recording; it goes once it is final",
            )
            .map_err(local_err)?;
        return Ok(Step::Deferred);
    }
    if !is_final(&path) {
        tracing::warn!(recording = %name, "the recording is not complete (no summary: a crash or a full disk cut it short); it is not archived until recovery makes it whole (`stagecal recover`, or the daemon's next start)");
        store.upload_dequeue(&name).map_err(local_err)?;
        return Ok(Step::Deferred);
    }
    let key = archive.key(plan.station.as_str(), &name);
    let failed = |e: ArchiveError| {
        let why = crate::outcome::sentence(&e);
        let _ = store.upload_failed(&name, &why);
        match e {
            ArchiveError::Io { .. } | ArchiveError::Changed { .. } => Failure::Local(why),
            _ => Failure::Unreachable(why),
        }
    };
    let stamp = crate::run::stored::FileStamp::read(&path).map_err(|e| {
        failed(ArchiveError::Io {
            path: path.display().to_string(),
            source: e,
        })
    })?;
    // An object found at the key before this data directory began writing it is never
    // uploaded over: the same bytes count as this upload, other bytes (another data
    // directory under this station id) are refused and the recording kept here. One it
    // began writing itself (an upload cut short, or one whose read-back failed) is
    // written again.
    let sent = match archive.existing(&key).await.map_err(failed)? {
        Some(size) if !up.started => {
            let here = digest_file(&path).map_err(failed)?;
            let there = archive.digest(&key).await.map_err(failed)?;
            if there != here {
                return Err(failed(ArchiveError::Occupied {
                    object: archive.shown(&key),
                    size,
                }));
            }
            here
        }
        _ => {
            store.upload_started(&name).map_err(local_err)?;
            archive.upload_file(&path, &key).await.map_err(failed)?
        }
    };
    // The run's report beside it, as the station analysed it, or analysed now (none: a
    // recording that cannot be analysed goes alone).
    let report = match store.get_run(&name).map_err(local_err)? {
        Some(run) => Some(run.report_json),
        None => report_of(&name),
    };
    if let Some(json) = report {
        let stem = name.strip_suffix(".mcap").unwrap_or(&name);
        let rkey = archive.key(plan.station.as_str(), &format!("{stem}.report.json"));
        archive
            .upload_bytes(json.into_bytes(), &rkey)
            .await
            .map_err(failed)?;
    }
    let verified = Verified {
        size: sent.size,
        sha256: sent.sha256,
        mtime_ns: i64::try_from(stamp.mtime_ns).unwrap_or(i64::MAX),
        object: archive.shown(&key),
        at_ns: crate::clock::now_ns(),
    };
    counted(
        status,
        |s| &mut s.uploaded,
        || store.upload_verified(&name, &verified),
    )
    .map_err(local_err)?;
    tracing::info!(recording = %name, object = ?archive.shown(&key), bytes = sent.size, "recording archived and verified");
    Ok(Step::Done)
}

/// Removes the local copies older than `keep_local` whose upload verified, each only
/// while it is still as verified and the archive still holds it.
fn prune(
    rt: &tokio::runtime::Runtime,
    archive: &Archive,
    store: &Store,
    plan: &Plan,
    status: &Mutex<UploadStatus>,
) {
    let Some(keep) = plan.keep_local else {
        return;
    };
    let now = crate::clock::now_ns();
    let before = now.saturating_sub(u64::try_from(keep.as_nanos()).unwrap_or(u64::MAX));
    let due = match store.uploads_to_remove(i64::try_from(before).unwrap_or(i64::MAX)) {
        Ok(d) => d,
        Err(e) => {
            tracing::error!(error = %e, "cannot read the uploads; no local copy is removed");
            return;
        }
    };
    for up in due {
        let Some(v) = &up.verified else { continue };
        let path = plan.recordings_dir.join(&up.recording);
        let stamp = match crate::run::stored::FileStamp::read(&path) {
            Ok(s) => s,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                // Removed by hand: nothing left to keep.
                let _ = store.upload_removed(&up.recording, now);
                continue;
            }
            Err(_) => continue,
        };
        if !crate::datadir::inputs::is_own_regular(&path) {
            continue;
        }
        if stamp.size != v.size || i64::try_from(stamp.mtime_ns).ok() != Some(v.mtime_ns) {
            let _ = store.upload_again(
                &up.recording,
                "the local file changed since its upload; it is uploaded again",
            );
            continue;
        }
        // Read back whole once more, just before the only local copy goes: an object
        // deleted, or rewritten even to the same length, keeps the recording here.
        let key = archive.key(plan.station.as_str(), &up.recording);
        let verified = super::Digest256 {
            size: v.size,
            sha256: v.sha256.clone(),
        };
        match rt.block_on(archive.verify(&key, &verified)) {
            Ok(()) => {}
            Err(e @ ArchiveError::Mismatch { .. }) => {
                tracing::warn!(recording = %up.recording, error = %e, "the archive's copy is not the one verified; the recording is kept and uploaded again");
                let _ = store.upload_again(
                    &up.recording,
                    "the archive's copy differs from the one verified",
                );
                continue;
            }
            Err(ArchiveError::Store {
                source: object_store::Error::NotFound { .. },
                ..
            }) => {
                tracing::warn!(recording = %up.recording, object = ?archive.shown(&key), "the archive no longer holds the recording; it is kept and uploaded again");
                let _ = store.upload_again(&up.recording, "the archive no longer holds it");
                continue;
            }
            Err(e) => {
                // The archive cannot say: keep the copy, try at the next round.
                tracing::warn!(recording = %up.recording, error = %e, "cannot check the archive's copy; the local copy is kept");
                return;
            }
        }
        match std::fs::remove_file(&path) {
            Ok(()) => {
                let _ = counted(
                    status,
                    |s| &mut s.removed,
                    || store.upload_removed(&up.recording, now),
                );
                tracing::info!(recording = %up.recording, object = %v.object, "local copy removed (keep_local_days); the archive holds it");
            }
            Err(e) => {
                tracing::warn!(recording = %up.recording, error = %e, "cannot remove the local copy");
            }
        }
    }
}
