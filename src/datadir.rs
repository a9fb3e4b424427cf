//! Who may write where: one owner per directory, one writer per recording.
//!
//! Owns the advisory locks (`flock(2)` on Unix, through `std::fs::File::try_lock`) that
//! keep two processes from destroying each other's data:
//!
//! - **A directory's owner** holds `DIR/stagecal.lock` ([`LOCK_FILE`]) exclusively for
//!   as long as it writes there: the daemon its `data_dir` (the results store) and its
//!   `recordings_dir` for its whole lifetime ([`DirLocks::for_daemon`]), `stagecal
//!   report` the data directory while it writes the store. The owner writes its PID and
//!   what it is into the file, so a refused process can name it ([`LockError::Held`]).
//!   The lock, not the file, is the truth: a file left by a dead process is taken over.
//! - **A recording's writer** (the recorder thread) holds its `.mcap` file exclusively
//!   while it writes it ([`try_lock_writer`]); crash recovery skips a file someone holds,
//!   so it only ever touches files whose writer is gone.
//!
//! The locks are advisory: they bind stagecal processes, not `cp` or an editor. They
//! are released by the kernel when the process dies (kill -9 included), so nothing is
//! ever stale. On a network filesystem they are only as good as its `flock` support.
//!
//! Must not touch: what is in the directories (the store, the recordings) beyond the
//! lock file itself.

pub mod inputs;
pub mod outputs;

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// Creates `dir` and its missing parents owner-only (0700), whatever the umask: the
/// directories stagecal makes for itself hold the results store, its users'
/// credentials and the recordings, which no other account may write (a umask of 000
/// would otherwise make them 0777). A directory that exists keeps its mode.
pub fn create_own_dir(dir: &Path) -> std::io::Result<()> {
    use std::os::unix::fs::DirBuilderExt;
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
}

/// The mode of each file stagecal creates, the umask taking more: its owner's to write,
/// anyone's to read, never another account's to change (a umask of 000 would otherwise
/// make a recording, a report page or a certificate 0666, for any account to replace).
pub const FILE_MODE: u32 = 0o644;

/// Creates `dir` and its missing parents for others to read and only their owner to
/// write (0755, the umask taking more), for what stagecal writes for people (the
/// nightly reports, a fleet page, a local archive). A directory that exists keeps its
/// mode.
pub fn create_shared_dir(dir: &Path) -> std::io::Result<()> {
    use std::os::unix::fs::DirBuilderExt;
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o755)
        .create(dir)
}

/// The lock file's name inside a locked directory.
pub const LOCK_FILE: &str = "stagecal.lock";

/// A directory could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds the directory.
    #[error(
        "{} is in use by {} (PID {}; lock file {}): a directory has one owner at a time; stop that process or use another directory",
        dir.display(),
        holder.as_deref().unwrap_or("another process"),
        pid.map_or_else(|| "unknown".to_string(), |p| p.to_string()),
        lock_file.display()
    )]
    Held {
        /// The directory.
        dir: PathBuf,
        /// The lock file in it.
        lock_file: PathBuf,
        /// The holder's PID, as it wrote it into the lock file.
        pid: Option<u32>,
        /// What the holder is (`stagecal serve`, `stagecal report`), as it wrote it.
        holder: Option<String>,
    },
    /// The directory could not be created.
    #[error("cannot create the directory {}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The lock file could not be created, opened or locked.
    #[error("cannot lock {}", path.display())]
    Io {
        /// The directory or lock file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// An exclusive hold on one directory; released when dropped.
#[derive(Debug)]
pub struct DirLock {
    dir: PathBuf,
    file: File,
    /// What [`DirLock::acquire`] made: the directories it created (deepest first) and
    /// whether the lock file is new, so that a start refused later can take them back
    /// ([`DirLock::undo`]).
    created_dirs: Vec<PathBuf>,
    created_file: bool,
}

impl DirLock {
    /// Creates `dir` if needed and takes its lock, writing `PID\nwho\n` into the lock
    /// file; [`LockError::Held`] (naming the holder's PID) when another process has it.
    ///
    /// Never waits. Two holds in one process conflict too (each is its own open file).
    pub fn acquire(dir: &Path, who: &str) -> Result<DirLock, LockError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| LockError::Io { path, source }
        };
        let created_dirs: Vec<PathBuf> = dir
            .ancestors()
            .take_while(|d| !d.as_os_str().is_empty() && std::fs::symlink_metadata(d).is_err())
            .map(Path::to_path_buf)
            .collect();
        create_own_dir(dir).map_err(|source| LockError::CreateDir {
            path: dir.to_path_buf(),
            source,
        })?;
        let path = dir.join(LOCK_FILE);
        let created_file = std::fs::symlink_metadata(&path).is_err();
        // Not truncated on open: the holder's PID must survive a refused opener.
        let mut file = {
            use std::os::unix::fs::OpenOptionsExt;
            OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .mode(FILE_MODE)
                .open(&path)
                .map_err(io(&path))?
        };
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                let mut lines = text.lines();
                let pid = lines.next().and_then(|l| l.trim().parse().ok());
                let holder = lines.next().map(str::to_string).filter(|s| !s.is_empty());
                return Err(LockError::Held {
                    dir: dir.to_path_buf(),
                    lock_file: path,
                    pid,
                    holder,
                });
            }
            Err(TryLockError::Error(e)) => return Err(io(&path)(e)),
        }
        let stamp = format!("{}\n{who}\n", std::process::id());
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| file.write_all(stamp.as_bytes()))
            .and_then(|()| file.sync_data())
            .map_err(io(&path))?;
        Ok(DirLock {
            dir: dir.to_path_buf(),
            file,
            created_dirs,
            created_file,
        })
    }

    /// Lets the lock go and removes what taking it made: the lock file if it was new,
    /// then each directory it created, if still empty. For a start refused after its
    /// directories were taken: a refused start changes no file.
    pub fn undo(self) {
        let lock_file = self.dir.join(LOCK_FILE);
        let (created_file, dirs) = (self.created_file, self.created_dirs.clone());
        drop(self);
        if created_file {
            let _ = std::fs::remove_file(lock_file);
        }
        for d in dirs {
            // Fails, and so keeps it, when something else was put there meanwhile.
            let _ = std::fs::remove_dir(d);
        }
    }

    /// Like [`DirLock::acquire`], but a directory that cannot be locked for another
    /// reason than a holder (not writable, no such parent) gives `None`: for callers
    /// that go on without writing there and report that themselves.
    pub fn acquire_if_writable(dir: &Path, who: &str) -> Result<Option<DirLock>, LockError> {
        match DirLock::acquire(dir, who) {
            Ok(l) => Ok(Some(l)),
            Err(e @ LockError::Held { .. }) => Err(e),
            Err(LockError::Io { path, source } | LockError::CreateDir { path, source }) => {
                tracing::warn!(path = %path.display(), error = %source, "cannot lock the directory; going on without its lock");
                Ok(None)
            }
        }
    }

    /// The locked directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        // Clear the PID before the lock goes (with the file, on close), so a file
        // left behind names no one.
        let _ = self.file.set_len(0);
    }
}

/// The daemon's holds: its data directory and its recordings directory (one hold when
/// both are the same directory).
#[derive(Debug)]
pub struct DirLocks(Vec<DirLock>);

impl DirLocks {
    /// Locks `data_dir` and `recordings_dir` (creating them) for `stagecal serve`.
    pub fn for_daemon(data_dir: &Path, recordings_dir: &Path) -> Result<DirLocks, LockError> {
        let first = DirLock::acquire(data_dir, "stagecal serve")?;
        let same = match (
            std::fs::canonicalize(data_dir),
            std::fs::canonicalize(recordings_dir),
        ) {
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        };
        let mut locks = vec![first];
        if !same {
            match DirLock::acquire(recordings_dir, "stagecal serve") {
                Ok(l) => locks.push(l),
                Err(e) => {
                    DirLocks(locks).undo();
                    return Err(e);
                }
            }
        }
        Ok(DirLocks(locks))
    }

    /// [`DirLock::undo`] for each hold, the last taken first.
    pub fn undo(self) {
        for l in self.0.into_iter().rev() {
            l.undo();
        }
    }

    /// The directories held.
    pub fn dirs(&self) -> impl Iterator<Item = &Path> {
        self.0.iter().map(DirLock::dir)
    }
}

/// Takes the exclusive writer's lock on an open recording without waiting: `Ok(false)`
/// when another open file (of this or another process) holds it.
pub fn try_lock_writer(file: &File) -> std::io::Result<bool> {
    match file.try_lock() {
        Ok(()) => Ok(true),
        Err(TryLockError::WouldBlock) => Ok(false),
        Err(TryLockError::Error(e)) => Err(e),
    }
}

/// True when a recording's writer (this or another process) holds `path` now: the
/// file is still being written, whatever name it is reached by (a hard link shares
/// the lock). Probed with a shared lock, released at once, so a writer is never kept
/// waiting; a file that cannot be opened is not held.
pub fn held_by_writer(path: &Path) -> bool {
    let Ok(file) = File::open(path) else {
        return false;
    };
    matches!(file.try_lock_shared(), Err(TryLockError::WouldBlock))
}

/// Writes `bytes` to `path` whole or not at all: into a new temporary file beside it
/// (a unique name, so two processes writing the same path never share one), synced,
/// then renamed over `path`. A reader, or a second process writing the same file, sees
/// the old file or one of the new ones, never a mixture or half of one; a crash leaves
/// the old file (and perhaps a `.tmp` beside it), never a truncated one.
///
/// Only a regular file (or a new path) is replaced so ([`Staged`]); what else a path
/// may be is the one policy of [`outputs::target`]: a device, a FIFO or the process's
/// own stream is written in place (renaming over `/dev/null` would swap the device for a
/// plain file for every program on the machine), a directory, block device or socket is
/// refused. A symbolic link keeps being a link: the file it points to is the one
/// replaced.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let staged = Staged::new(path)?;
    if staged.in_place() {
        let mut f = outputs::open_stream(staged.path())?;
        return f.write_all(bytes).and_then(|()| f.flush());
    }
    let mut f = {
        use std::os::unix::fs::OpenOptionsExt;
        OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(FILE_MODE)
            .open(staged.path())?
    };
    f.write_all(bytes)?;
    f.sync_all()?;
    drop(f);
    staged.commit()
}

/// A file written whole or not at all by a writer of its own (the recording of
/// `simulate`): [`Staged::path`] is a temporary name beside the target, unique to the
/// process and the call, which [`Staged::commit`] renames over the target once it is
/// complete; dropped without a commit (an error, a signal), the temporary file is
/// removed. So a crash or a stop midway leaves the target as it was.
///
/// The target goes through [`outputs::target`]: a stream (a device, a FIFO) is written
/// in place ([`Staged::in_place`]), as [`write_atomic`] says why; a symbolic link's
/// file is the one replaced; a directory, block device or socket is refused here,
/// before anything is written.
#[derive(Debug)]
pub struct Staged {
    target: PathBuf,
    tmp: Option<PathBuf>,
}

impl Staged {
    /// Where to write `path` whole (nothing is created yet).
    pub fn new(path: &Path) -> std::io::Result<Staged> {
        use std::sync::atomic::{AtomicU64, Ordering};
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let target = match outputs::target(path)? {
            outputs::Target::File(p) => p,
            outputs::Target::Stream(p) => {
                return Ok(Staged {
                    target: p,
                    tmp: None,
                })
            }
        };
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".into());
        // Unique per process (the PID) and per call (the counter): `create_new` never
        // opens another writer's file. Hidden, and not `.mcap`: no listing of
        // recordings takes it for one.
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let tmp = target.with_file_name(format!(".{name}.{}.{n}.tmp", std::process::id()));
        Ok(Staged {
            target,
            tmp: Some(tmp),
        })
    }

    /// Where to write: the temporary file, or the target itself when [`Staged::in_place`].
    pub fn path(&self) -> &Path {
        self.tmp.as_deref().unwrap_or(&self.target)
    }

    /// True when the target is written in place (it is not a regular file).
    pub fn in_place(&self) -> bool {
        self.tmp.is_none()
    }

    /// Renames the complete temporary file over the target.
    pub fn commit(mut self) -> std::io::Result<()> {
        match self.tmp.take() {
            Some(tmp) => std::fs::rename(&tmp, &self.target).inspect_err(|_| {
                let _ = std::fs::remove_file(&tmp);
            }),
            None => Ok(()),
        }
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if let Some(tmp) = self.tmp.take() {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whole or not at all: the file is replaced, nothing is left beside it, and a path
    /// that cannot take the file (a directory) is an error that leaves it as it was.
    #[test]
    fn the_directories_stagecal_makes_are_its_owners_only_and_existing_ones_keep_their_mode() {
        use std::os::unix::fs::PermissionsExt;
        let tmp = tempfile::tempdir().unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        let locked = tmp.path().join("a/b/data");
        let _l = DirLock::acquire(&locked, "test").unwrap();
        let made = tmp.path().join("c/made");
        create_own_dir(&made).unwrap();
        for d in [
            tmp.path().join("a"),
            tmp.path().join("a/b"),
            locked.clone(),
            tmp.path().join("c"),
            made.clone(),
        ] {
            // At most 0700 (the umask may take more, never add).
            assert_eq!(mode(&d) & 0o077, 0, "{} is {:o}", d.display(), mode(&d));
        }
        let open = tmp.path().join("open");
        std::fs::create_dir(&open).unwrap();
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o755)).unwrap();
        let _o = DirLock::acquire(&open, "test").unwrap();
        assert_eq!(mode(&open), 0o755);
    }

    #[test]
    fn write_atomic_replaces_whole_and_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.json");
        std::fs::write(&p, "old, longer than the new text").unwrap();
        write_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "{names:?}");
        let sub = dir.path().join("sub");
        std::fs::create_dir(&sub).unwrap();
        assert!(write_atomic(&sub, b"x").is_err());
        assert!(sub.is_dir());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }

    /// A path that is not a regular file is written in place, and stays what it was: a
    /// FIFO here (the same kind of node as `/dev/null`, a character device, which a
    /// test cannot make without root). Before the fix, the rename made it a plain file.
    #[cfg(unix)]
    #[test]
    fn a_fifo_or_device_is_written_in_place_not_replaced() {
        use std::os::unix::fs::FileTypeExt;
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("pipe");
        let st = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(st.success());
        // The reader is opened first, non-blocking, so that the write finds it and a
        // regression fails here rather than hanging.
        use std::os::unix::fs::OpenOptionsExt;
        let mut reader = OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(&fifo)
            .unwrap();
        write_atomic(&fifo, b"report text").unwrap();
        let t = std::fs::symlink_metadata(&fifo).unwrap().file_type();
        assert!(t.is_fifo(), "{t:?}");
        let mut got = Vec::new();
        reader.read_to_end(&mut got).unwrap();
        assert_eq!(got, b"report text");
        // Nothing was left beside it.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    /// A symbolic link stays a link; the file it points to gets the new text.
    #[cfg(unix)]
    #[test]
    fn a_symlink_stays_a_link_and_its_target_is_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("real.json");
        std::fs::write(&target, "old").unwrap();
        let link = dir.path().join("latest.json");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }

    /// Two writers of the same file at once (threads here; processes behave the same):
    /// every read sees one whole version, never a mixture.
    #[test]
    fn concurrent_writers_never_mix() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.csv");
        let a = vec![b'a'; 1 << 20];
        let b = vec![b'b'; 1 << 19];
        std::thread::scope(|s| {
            for bytes in [&a, &b] {
                let p = &p;
                s.spawn(move || {
                    for _ in 0..20 {
                        write_atomic(p, bytes).unwrap();
                    }
                });
            }
            s.spawn(|| {
                for _ in 0..200 {
                    if let Ok(got) = std::fs::read(&p) {
                        assert!(got == a || got == b, "a mixture of {} bytes", got.len());
                    }
                }
            });
        });
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_second_hold_is_refused_naming_the_directory_and_pid_until_the_first_goes() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("var");
        let first = DirLock::acquire(&dir, "stagecal serve").unwrap();
        let text = std::fs::read_to_string(dir.join(LOCK_FILE)).unwrap();
        assert_eq!(text, format!("{}\nstagecal serve\n", std::process::id()));
        let err = DirLock::acquire(&dir, "stagecal report").unwrap_err();
        match &err {
            LockError::Held { pid, holder, .. } => {
                assert_eq!(*pid, Some(std::process::id()));
                assert_eq!(holder.as_deref(), Some("stagecal serve"));
            }
            e => panic!("{e:?}"),
        }
        let msg = err.to_string();
        assert!(msg.contains(&dir.display().to_string()), "{msg}");
        assert!(
            msg.contains(&format!("PID {}", std::process::id())),
            "{msg}"
        );
        // The refused opener left the holder's PID in place.
        assert_eq!(std::fs::read_to_string(dir.join(LOCK_FILE)).unwrap(), text);
        // `acquire_if_writable` refuses a held directory too.
        assert!(DirLock::acquire_if_writable(&dir, "x").is_err());
        drop(first);
        let again = DirLock::acquire(&dir, "stagecal report").unwrap();
        assert_eq!(again.dir(), dir);
    }

    #[test]
    fn the_daemon_holds_both_directories_and_one_when_they_are_the_same() {
        let tmp = tempfile::tempdir().unwrap();
        let (data, rec) = (tmp.path().join("var"), tmp.path().join("recordings"));
        let locks = DirLocks::for_daemon(&data, &rec).unwrap();
        assert_eq!(locks.dirs().count(), 2);
        for d in [&data, &rec] {
            assert!(matches!(
                DirLock::acquire(d, "t"),
                Err(LockError::Held { .. })
            ));
        }
        drop(locks);
        let same = DirLocks::for_daemon(&data, &tmp.path().join("var/../var")).unwrap();
        assert_eq!(same.dirs().count(), 1);
    }

    #[test]
    fn a_writer_lock_excludes_a_second_open_file() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("r.mcap");
        let a = File::create(&p).unwrap();
        assert!(try_lock_writer(&a).unwrap());
        let b = File::open(&p).unwrap();
        assert!(!try_lock_writer(&b).unwrap());
        drop(a);
        assert!(try_lock_writer(&b).unwrap());
    }
}
