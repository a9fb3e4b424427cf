//! What an output path may be, one policy for every command that writes: `replay --out`
//! and `--compensation`, `simulate --out` and `--truth`, `recover OUT`, `acquire --out`,
//! the nightly report's files, the daemon's recordings.
//!
//! - **A new path, or a regular file** (also through a symbolic link, which stays a
//!   link): written whole, into a temporary file beside it renamed over it
//!   ([`super::write_atomic`]), or, for a recording written as it is acquired, in place.
//! - **A character device or a FIFO** (`/dev/null`, a terminal, a pipe a script reads),
//!   and the process's own streams by name (`/dev/stdout`, `/dev/stderr`, `/dev/fd/N`,
//!   `/proc/self/fd/N`, whatever they point to): written in place, as a stream. That is
//!   what a user naming one means; renaming a file over it would swap the device for a
//!   plain file for every program on the machine. A FIFO nobody reads is refused at
//!   once (it would block for ever).
//! - **Anything else that exists** (a directory, a block device, a socket): refused
//!   before anything is written, naming the kind.
//!
//! And across a command's paths ([`Plan`]): every output is distinct from every other
//! output and from every input, checked before the first byte is written, so no output
//! overwrites another or destroys what the command reads; and an output that is already
//! a file (a regular file, or a link to one) is replaced only when the command was
//! given `--force`: a recording or a report made earlier is never lost to a repeated
//! command line without a word.

use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};

/// Where the bytes of an output go.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// A regular file (or a new one) at this path, symlinks resolved: replaced whole.
    File(PathBuf),
    /// A stream (device, FIFO, the process's stdout…): opened and written as it is.
    Stream(PathBuf),
}

/// An output path this policy refuses, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused {
    /// The path as given.
    pub path: PathBuf,
    /// What it is and why it is not written.
    pub why: String,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.why)
    }
}

impl std::error::Error for Refused {}

impl From<Refused> for std::io::Error {
    fn from(r: Refused) -> std::io::Error {
        std::io::Error::new(std::io::ErrorKind::InvalidInput, r.why)
    }
}

/// The process's own streams, named: written into whatever they are (a terminal, a
/// pipe, or a file the shell opened, which must not be replaced under the shell).
fn names_own_stream(path: &Path) -> bool {
    let s = path.as_os_str().to_string_lossy();
    s == "/dev/stdout"
        || s == "/dev/stderr"
        || s.starts_with("/dev/fd/")
        || s.starts_with("/proc/self/fd/")
}

/// What `path` is as an output. See the module docs.
pub fn target(path: &Path) -> Result<Target, Refused> {
    let refuse = |why: String| Refused {
        path: path.to_path_buf(),
        why,
    };
    if names_own_stream(path) {
        return Ok(Target::Stream(path.to_path_buf()));
    }
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        // New; or a link to a file not there yet, which is the file made (the link
        // stays a link, as for a link to an existing file).
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return dangling(path)
                .map(Target::File)
                .map_err(|e| refuse(format!("cannot be resolved: {e}")));
        }
        Err(e) => return Err(refuse(format!("cannot be examined: {e}"))),
    };
    let t = meta.file_type();
    if t.is_file() {
        let linked = std::fs::symlink_metadata(path)
            .map(|m| m.file_type().is_symlink())
            .unwrap_or(false);
        return Ok(Target::File(if linked {
            std::fs::canonicalize(path).map_err(|e| refuse(format!("cannot be resolved: {e}")))?
        } else {
            path.to_path_buf()
        }));
    }
    if t.is_dir() {
        return Err(refuse("is a directory, not a file".into()));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_char_device() || t.is_fifo() {
            return Ok(Target::Stream(path.to_path_buf()));
        }
        if t.is_block_device() {
            return Err(refuse(
                "is a block device (a disk): refusing to write over it".into(),
            ));
        }
        if t.is_socket() {
            return Err(refuse(
                "is a socket, which cannot be written as a file".into(),
            ));
        }
    }
    Err(refuse(
        "is neither a regular file, a character device nor a FIFO".into(),
    ))
}

/// Where a path that does not exist would be created: itself, or, for a symbolic link to
/// nothing (a chain of them), the path its last link names.
fn dangling(path: &Path) -> std::io::Result<PathBuf> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = std::fs::read_link(&p)?;
                p = match p.parent() {
                    Some(dir) if to.is_relative() => dir.join(to),
                    _ => to,
                };
            }
            _ => return Ok(p),
        }
    }
    Err(std::io::Error::other(
        "more than 40 symbolic links in a chain",
    ))
}

/// Removes an earlier run's output at `path` that this run does not write again, so
/// that it cannot pass for part of this run: a regular file, or a link itself (never
/// its target); a directory, device or FIFO there is left. Nothing there is no error.
pub fn remove_earlier(path: &Path) -> std::io::Result<()> {
    let earlier = std::fs::symlink_metadata(path)
        .is_ok_and(|m| m.file_type().is_file() || m.file_type().is_symlink());
    if earlier {
        std::fs::remove_file(path)?;
    }
    Ok(())
}

/// Opens a [`Target::Stream`] for writing. A FIFO is opened without waiting: one that
/// no process reads is an error at once, not a hang.
pub fn open_stream(path: &Path) -> std::io::Result<File> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        use std::os::unix::io::AsRawFd;
        let f = OpenOptions::new()
            .write(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(path)
            .map_err(|e| {
                if e.raw_os_error() == Some(libc::ENXIO) {
                    std::io::Error::new(
                        e.kind(),
                        "is a FIFO that no process reads (nothing would take the output)",
                    )
                } else {
                    e
                }
            })?;
        // Writes block as usual once it is open (a full pipe waits for its reader).
        // SAFETY: fcntl on a descriptor this function owns, with integer arguments.
        unsafe {
            let fd = f.as_raw_fd();
            let flags = libc::fcntl(fd, libc::F_GETFL);
            if flags >= 0 {
                libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK);
            }
        }
        Ok(f)
    }
    #[cfg(not(unix))]
    {
        OpenOptions::new().write(true).open(path)
    }
}

/// A path compared as a file: by device and inode when it exists (so a hard link or a
/// symbolic link is the file it names), else by its absolute form (the parent
/// resolved), so `x.csv`, `./x.csv` and `dir/../x.csv` are one file before any of them
/// is written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Identity {
    Inode(u64, u64),
    Path(PathBuf),
}

pub fn identity(path: &Path) -> Identity {
    #[cfg(unix)]
    if let Ok(m) = std::fs::metadata(path) {
        use std::os::unix::fs::MetadataExt;
        return Identity::Inode(m.dev(), m.ino());
    }
    let made = dangling(path).unwrap_or_else(|_| path.to_path_buf());
    let abs = std::path::absolute(&made).unwrap_or(made);
    let resolved = match (abs.parent(), abs.file_name()) {
        (Some(dir), Some(name)) => std::fs::canonicalize(dir)
            .map(|d| d.join(name))
            .unwrap_or(abs.clone()),
        _ => abs.clone(),
    };
    Identity::Path(resolved)
}

/// A command's outputs and inputs, checked together before anything is written.
#[derive(Debug, Default)]
pub struct Plan {
    outputs: Vec<(String, PathBuf)>,
    inputs: Vec<(String, PathBuf)>,
    force: bool,
}

/// Two paths of one command that must not be one file, and are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Clash {
    /// The output, as its flag and path (`--compensation z.csv`).
    pub subject: String,
    /// What else it is.
    pub detail: String,
}

impl std::fmt::Display for Clash {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.subject, self.detail)
    }
}

impl std::error::Error for Clash {}

impl Plan {
    /// A plan with nothing in it.
    pub fn new() -> Plan {
        Plan::default()
    }

    /// An output of `flag` (`--out`, `OUT`, `--out (tables)`).
    pub fn output(&mut self, flag: &str, path: &Path) -> &mut Plan {
        self.outputs.push((flag.to_string(), path.to_path_buf()));
        self
    }

    /// Whether an output that is already a file may be replaced (the command's
    /// `--force`).
    pub fn force(&mut self, force: bool) -> &mut Plan {
        self.force = force;
        self
    }

    /// An input of `flag` (`--config`, `--stage`; empty for a positional one).
    pub fn input(&mut self, flag: &str, path: &Path) -> &mut Plan {
        self.inputs.push((flag.to_string(), path.to_path_buf()));
        self
    }

    /// Every output is something this policy writes ([`target`]), none is an input, none
    /// is a file that exists unless [`Plan::force`] (the process's own stdout by any
    /// name is a stream, never refused so: `> F --out F` is what was asked), and no two
    /// are one file. Two outputs into one character device (`--out /dev/null
    /// --compensation /dev/null`, or a terminal) may be: it takes what it is given. Two
    /// into one FIFO, or into the process's stdout by two names, are refused: the reader
    /// would get both mixed.
    ///
    /// An output that is the process's own stdout (`--out /dev/stdout`, or `> F` with
    /// `--out F`) takes stdout from the command: its own lines (`wrote …`) go to stderr
    /// from then on ([`crate::outcome::stdout_taken`]), so they never land in the
    /// output's bytes.
    pub fn check(&self) -> Result<(), Clash> {
        let mut seen: Vec<(Identity, &str, &Path)> = Vec::new();
        let stdout = stdout_identity();
        let mut takes_stdout = false;
        for (flag, path) in &self.outputs {
            let subject = format!("{flag} {}", path.display());
            if let Err(r) = target(path) {
                return Err(Clash {
                    subject,
                    detail: r.why,
                });
            }
            let id = identity(path);
            for (iflag, ipath) in &self.inputs {
                if identity(ipath) == id {
                    let named = if iflag.is_empty() {
                        ipath.display().to_string()
                    } else {
                        format!("{iflag} {}", ipath.display())
                    };
                    return Err(Clash {
                        subject,
                        detail: format!(
                            "is the input {named}: refusing to overwrite what the command reads"
                        ),
                    });
                }
            }
            if !is_char_device(path) {
                if let Some((_, oflag, opath)) = seen.iter().find(|(i, _, _)| *i == id) {
                    return Err(Clash {
                        subject,
                        detail: format!(
                            "is also {oflag} {}: each output must be a file of its own, or one would overwrite the other",
                            opath.display()
                        ),
                    });
                }
            }
            let own_stream = names_own_stream(path) || stdout.as_ref() == Some(&id);
            if !self.force && !own_stream && std::fs::metadata(path).is_ok_and(|m| m.is_file()) {
                return Err(Clash {
                    subject,
                    detail: "exists: refusing to replace it without --force".into(),
                });
            }
            takes_stdout |= names_stdout(path) || stdout.as_ref() == Some(&id);
            seen.push((id, flag, path));
        }
        if takes_stdout {
            crate::outcome::stdout_taken();
        }
        Ok(())
    }
}

/// True when `path` (followed) is a character device.
fn is_char_device(path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        std::fs::metadata(path).is_ok_and(|m| m.file_type().is_char_device())
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        false
    }
}

/// The process's stdout by one of its own names.
fn names_stdout(path: &Path) -> bool {
    let s = path.as_os_str().to_string_lossy();
    s == "/dev/stdout" || s == "/dev/fd/1" || s == "/proc/self/fd/1"
}

/// What stdout is as a file, unless it is a character device (a terminal, /dev/null),
/// which an output may share with the command's own lines.
fn stdout_identity() -> Option<Identity> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::{FileTypeExt, MetadataExt};
        let m = std::fs::metadata("/dev/fd/1")
            .or_else(|_| std::fs::metadata("/proc/self/fd/1"))
            .ok()?;
        (!m.file_type().is_char_device()).then(|| Identity::Inode(m.dev(), m.ino()))
    }
    #[cfg(not(unix))]
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn new_regular_and_linked_paths_are_files_and_a_directory_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let new = d.path().join("new.json");
        assert_eq!(target(&new), Ok(Target::File(new.clone())));
        std::fs::write(&new, "x").unwrap();
        assert_eq!(target(&new), Ok(Target::File(new.clone())));
        #[cfg(unix)]
        {
            let link = d.path().join("link.json");
            std::os::unix::fs::symlink(&new, &link).unwrap();
            assert_eq!(
                target(&link),
                Ok(Target::File(std::fs::canonicalize(&new).unwrap()))
            );
        }
        let why = target(d.path()).unwrap_err().why;
        assert!(why.contains("is a directory"), "{why}");
    }

    #[cfg(unix)]
    #[test]
    fn a_fifo_and_the_own_streams_are_streams_and_a_socket_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let fifo = d.path().join("p");
        assert!(std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success());
        assert_eq!(target(&fifo), Ok(Target::Stream(fifo.clone())));
        // Nobody reads it: refused at once, not a hang.
        let e = open_stream(&fifo).unwrap_err();
        assert!(e.to_string().contains("no process reads"), "{e}");
        for own in ["/dev/stdout", "/dev/stderr", "/dev/fd/1", "/proc/self/fd/2"] {
            assert_eq!(target(Path::new(own)), Ok(Target::Stream(own.into())));
        }
        let sock = d.path().join("s");
        let _l = std::os::unix::net::UnixListener::bind(&sock).unwrap();
        assert!(target(&sock).unwrap_err().why.contains("socket"));
        assert_eq!(
            target(Path::new("/dev/null")),
            Ok(Target::Stream("/dev/null".into()))
        );
    }

    #[test]
    fn a_plan_refuses_an_output_that_is_an_input_or_another_output() {
        let d = tempfile::tempdir().unwrap();
        let input = d.path().join("r.mcap");
        std::fs::write(&input, "m").unwrap();
        let out = d.path().join("r.csv");
        let dotted = d.path().join(".").join("r.csv");
        // Two spellings of one path that does not exist yet.
        let c = Plan::new()
            .input("", &input)
            .output("--out", &out)
            .output("--compensation", &dotted)
            .check()
            .unwrap_err();
        assert!(c.subject.starts_with("--compensation"), "{c}");
        assert!(c.detail.contains("is also --out"), "{c}");
        let c = Plan::new()
            .input("", &input)
            .output("--out", &input)
            .check()
            .unwrap_err();
        assert!(c.detail.contains("is the input"), "{c}");
        Plan::new()
            .input("", &input)
            .output("--out", &out)
            .output("--compensation", &d.path().join("t.csv"))
            .check()
            .unwrap();
        // Two outputs into one stream are what was asked.
        #[cfg(unix)]
        Plan::new()
            .output("--out", Path::new("/dev/null"))
            .output("--compensation", Path::new("/dev/null"))
            .check()
            .unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_hard_link_is_the_same_file() {
        let d = tempfile::tempdir().unwrap();
        let a = d.path().join("a.mcap");
        std::fs::write(&a, "m").unwrap();
        let b = d.path().join("b.mcap");
        std::fs::hard_link(&a, &b).unwrap();
        let c = Plan::new()
            .input("", &a)
            .output("OUT", &b)
            .check()
            .unwrap_err();
        assert!(c.detail.contains("is the input"), "{c}");
    }
}
