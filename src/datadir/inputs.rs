//! What an input path may be, one policy for every file a command or the daemon reads:
//!
//! - **Configuration-type files** (`--config`, `--stage`, `--instruments`, the daemon's
//!   config, the nightly instruments): a regular file of at most [`CONFIG_LIMIT`] bytes,
//!   read whole ([`read_config`]). `/dev/zero`, a FIFO or a 2 GB file is refused naming
//!   the file and the limit, before it is read.
//! - **Recordings given by name** (`replay`, `info`, `recover`): a regular file, or a
//!   stream (a FIFO such as a shell's `<(…)`, a character device, `/dev/stdin`) read once
//!   in file order ([`open_recording`]); a directory, a block device or a socket is
//!   refused.
//! - **Recordings found by a scan** (the daemon's recordings directory, its start-up
//!   recovery, the nightly report's collection): regular files only
//!   ([`is_regular`]); anything else is skipped, so a FIFO there never blocks a thread.
//!
//! Every open is non-blocking (`O_NONBLOCK`, cleared once the file is known): opening a
//! FIFO nobody writes would otherwise wait for ever, before its kind could be checked.

use std::fs::File;
use std::io::Read;
use std::path::Path;

/// The largest configuration-type file read, bytes: 1 MiB, some thousand times the
/// largest shipped (`deploy/instruments.toml` is under 3 KB).
pub const CONFIG_LIMIT: u64 = 1 << 20;

/// What an opened input is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A regular file: its length is known, it can be read more than once.
    Regular,
    /// A FIFO or character device: read once, in order.
    Stream,
}

fn kind_words(t: &std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    if t.is_dir() {
        "a directory"
    } else if t.is_symlink() {
        "a symbolic link"
    } else {
        "not a regular file"
    }
}

fn invalid(why: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, why)
}

/// Opens `path` for reading without blocking on a FIFO, and says what it is.
fn open_nonblocking(path: &Path) -> std::io::Result<(File, std::fs::FileType)> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        use std::os::unix::io::AsRawFd;
        let f = std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(path)?;
        let t = f.metadata()?.file_type();
        // SAFETY: fcntl on a descriptor this function owns, with integer arguments.
        unsafe {
            let fd = f.as_raw_fd();
            let flags = libc::fcntl(fd, libc::F_GETFL);
            if flags >= 0 {
                libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK);
            }
        }
        Ok((f, t))
    }
    #[cfg(not(unix))]
    {
        let f = File::open(path)?;
        let t = f.metadata()?.file_type();
        Ok((f, t))
    }
}

/// Opens a regular file; anything else is refused naming what it is.
pub fn open_regular(path: &Path) -> std::io::Result<File> {
    let (f, t) = open_nonblocking(path)?;
    if !t.is_file() {
        return Err(invalid(format!(
            "is {}, not a regular file",
            kind_words(&t)
        )));
    }
    Ok(f)
}

/// Reads a configuration-type file whole: a regular file of at most `limit` bytes, in
/// UTF-8. The error says which rule it broke (the caller names the file).
pub fn read_config_limited(path: &Path, limit: u64) -> std::io::Result<String> {
    let f = open_regular(path)?;
    let len = f.metadata()?.len();
    let too_big = |n: u64| {
        invalid(format!(
            "is {n} bytes, more than the limit of {limit} bytes for a configuration file"
        ))
    };
    if len > limit {
        return Err(too_big(len));
    }
    // The file may grow while it is read: never more than the limit is taken.
    let mut bytes = Vec::with_capacity(len as usize);
    f.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_big(bytes.len() as u64));
    }
    String::from_utf8(bytes).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("is not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// [`read_config_limited`] at [`CONFIG_LIMIT`].
pub fn read_config(path: &Path) -> std::io::Result<String> {
    read_config_limited(path, CONFIG_LIMIT)
}

/// Opens a recording given by name: a regular file, or a stream (FIFO, character
/// device) to be read once in order. A directory, block device or socket is refused.
pub fn open_recording(path: &Path) -> std::io::Result<(File, Kind)> {
    let (f, t) = open_nonblocking(path)?;
    if t.is_file() {
        return Ok((f, Kind::Regular));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() || t.is_char_device() {
            return Ok((f, Kind::Stream));
        }
    }
    Err(invalid(format!(
        "is {}, not a recording file",
        kind_words(&t)
    )))
}

/// True when `path` is a regular file (a symbolic link to one included): what a scan of
/// a directory takes. Looks only at the metadata: opens nothing, so it never blocks.
pub fn is_regular(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| m.is_file())
}

/// True when `path` itself is a regular file: not a symbolic link, whatever it names.
/// What the daemon rewrites or serves from its own directories must be that: a link
/// there would carry a write or a read outside them.
pub fn is_own_regular(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_file())
}

/// True when `path` itself is a directory, not a symbolic link to one.
pub fn is_own_dir(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_dir())
}

/// A file's modification time, ns since the Unix epoch (0 when the system has none):
/// with its size, what the store keys a recording's analysis by.
pub fn mtime_ns(meta: &std::fs::Metadata) -> u64 {
    meta.modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// The SHA-256 of the file at `path` (lower-case hex) and its size, read in 1 MiB
/// pieces: what a certificate states of a recording it rests on, however large.
pub fn sha256_file(path: &Path) -> std::io::Result<(String, u64)> {
    use sha2::Digest;
    let mut f = File::open(path)?;
    let mut h = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf)?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    Ok((hex(&h.finalize()), n))
}

/// Bytes as lower-case hex: the one spelling of every digest stagecal writes (a
/// recording's SHA-256, a token's credential, an audit entry, an analysis version).
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_file_is_the_digest_of_the_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("abc");
        std::fs::write(&p, b"abc").unwrap();
        // FIPS 180-2's example: SHA-256("abc").
        let want = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
        assert_eq!(sha256_file(&p).unwrap(), (want.to_string(), 3));
        // Across the 1 MiB pieces: the digest of 3 MiB + 1 byte of zeros, from memory.
        let big = vec![0u8; 3 * (1 << 20) + 1];
        std::fs::write(&p, &big).unwrap();
        use sha2::Digest;
        let whole: String = sha2::Sha256::digest(&big)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(sha256_file(&p).unwrap(), (whole, big.len() as u64));
        assert!(sha256_file(&dir.path().join("none")).is_err());
    }

    #[test]
    fn a_config_at_the_limit_is_read_and_one_byte_more_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("c.toml");
        std::fs::write(&p, "a = 1\n").unwrap();
        assert_eq!(read_config_limited(&p, 6).unwrap(), "a = 1\n");
        let e = read_config_limited(&p, 5).unwrap_err().to_string();
        assert_eq!(
            e,
            "is 6 bytes, more than the limit of 5 bytes for a configuration file"
        );
        let e = read_config(d.path()).unwrap_err().to_string();
        assert!(e.contains("is a directory, not a regular file"), "{e}");
    }

    #[cfg(unix)]
    #[test]
    fn special_files_are_refused_as_configs_without_blocking() {
        // /dev/zero is endless; a FIFO nobody writes would block a plain open for ever.
        let e = read_config(Path::new("/dev/zero")).unwrap_err().to_string();
        assert_eq!(e, "is a character device, not a regular file");
        let d = tempfile::tempdir().unwrap();
        let fifo = d.path().join("p");
        assert!(std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success());
        let e = read_config(&fifo).unwrap_err().to_string();
        assert_eq!(e, "is a FIFO, not a regular file");
        assert!(!is_regular(&fifo));
        // As a recording given by name, a FIFO is a stream (a shell's `<(…)`).
        assert_eq!(open_recording(&fifo).unwrap().1, Kind::Stream);
        let e = open_recording(d.path()).unwrap_err().to_string();
        assert_eq!(e, "is a directory, not a recording file");
    }
}
