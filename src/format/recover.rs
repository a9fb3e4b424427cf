//! `stagecal recover` and the daemon's recovery at start: a truncated recording
//! rewritten as a valid indexed file, next to it or in place.

use super::summary::read_summary;
use super::writer::RecordingWriter;
use super::FormatError;
use serde::Serialize;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, Write};
use std::path::Path;

/// What `recover` did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Recovery {
    /// Messages copied into the new file.
    pub kept: u64,
    /// Log time of the last message kept, ns.
    pub last_log_time: Option<u64>,
    /// Why the input ended early (None when it was complete).
    pub input_problem: Option<String>,
    /// The input ended on damage (a chunk whose CRC or framing is wrong, bytes after its
    /// footer), not on a cut: what followed the damage is not in the copy.
    pub damaged: bool,
    /// Why the input's summary section could not be used, when it was there but
    /// damaged: the copy has a new one (the messages are read in file order either way).
    pub summary_damage: Option<String>,
}

/// What [`recover_in_place`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum InPlace {
    /// The file has its summary: nothing to do.
    Complete,
    /// A live writer holds the file (its writer lock): it was not touched.
    Held,
    /// The file was rewritten.
    Recovered(Recovery),
}

/// The MCAP magic, at both ends of a file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Rewrites every complete message of `input` (a truncated or complete recording)
/// into `output` as a valid indexed MCAP file with a summary.
///
/// Never destroys: an `output` that is `input` itself (the same file by device and
/// inode: through a symlink, a hard link or another spelling of the path) is
/// [`FormatError::SameFile`], before anything is written; the new file is written next to `output` under a
/// temporary name, verified (its summary must count the messages kept) and only then
/// renamed over `output`. An empty or non-MCAP input is [`FormatError::NotMcap`], one
/// without a single complete message [`FormatError::Empty`]: never a "recovered" file.
pub fn recover(input: &Path, output: &Path) -> Result<Recovery, FormatError> {
    // One file by any name (a link, `./x`): the policy every command's plan uses.
    use crate::datadir::outputs::identity;
    if identity(input) == identity(output) {
        return Err(FormatError::SameFile {
            input: input.display().to_string(),
            output: output.display().to_string(),
        });
    }
    match open_input(input)? {
        Input::File(file) => {
            let meta = file.metadata().ok();
            let len = meta.as_ref().map(|m| m.len());
            let written = meta.and_then(|m| m.modified().ok());
            let summary_damage = match super::summary::read_summary_why(input)? {
                Err(super::summary::NoSummary::Damaged(why)) => Some(why),
                _ => None,
            };
            let mut r = recover_to(input, file, len, output, None, written)?;
            r.summary_damage = summary_damage.or(r.summary_damage);
            Ok(r)
        }
        // A stream given by name (`<(…)`): read once, its magic already taken.
        Input::Stream(head, file) => recover_to(
            input,
            std::io::Cursor::new(head).chain(file),
            None,
            output,
            None,
            None,
        ),
    }
}

/// Recovers `path` in place when it has no summary (the daemon's crash recovery):
/// as [`recover`] with the file as its own output, written to a temporary file and
/// renamed over it once verified. A file whose writer still holds it is
/// [`InPlace::Held`] and not touched; the lock is held here until the rename.
pub fn recover_in_place(path: &Path) -> Result<InPlace, FormatError> {
    let Input::File(file) = open_input(path)? else {
        return Err(FormatError::Io {
            path: path.display().to_string(),
            source: std::io::Error::other("is a stream, not a file that can be repaired in place"),
        });
    };
    let io = |source| FormatError::Io {
        path: path.display().to_string(),
        source,
    };
    if !crate::datadir::try_lock_writer(&file).map_err(io)? {
        return Ok(InPlace::Held);
    }
    if read_summary(path)?.is_some() {
        return Ok(InPlace::Complete);
    }
    // A duplicate shares the lock, which `file` keeps until the rename is done.
    let reading = file.try_clone().map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    let written = meta.modified().ok();
    let r = recover_to(
        path,
        reading,
        Some(meta.len()),
        path,
        Some(meta.permissions()),
        written,
    )
    .map(InPlace::Recovered);
    drop(file);
    r
}

/// Opens a recording to recover, refusing an empty file or one without the MCAP magic.
/// A recording opened to be recovered.
enum Input {
    /// A regular file, at its start.
    File(File),
    /// A stream, with the bytes of its start already read from it.
    Stream(Vec<u8>, File),
}

fn open_input(input: &Path) -> Result<Input, FormatError> {
    let name = input.display().to_string();
    let io = |source| FormatError::Io {
        path: name.clone(),
        source,
    };
    // The magic is read first; a regular file is then read again from its start, a
    // stream (a FIFO, `<(…)`) goes on from there. Opened without blocking, so that a
    // FIFO nobody writes is not waited on at the open.
    let (mut file, kind) = crate::datadir::inputs::open_recording(input).map_err(io)?;
    let mut head = [0u8; 8];
    let mut got = 0;
    while got < head.len() {
        match file.read(&mut head[got..]).map_err(io)? {
            0 => break,
            n => got += n,
        }
    }
    let detail = match got {
        0 => Some("the file is empty (0 bytes)".to_string()),
        n if n < MAGIC.len() => Some(format!(
            "it is {n} bytes long, shorter than the 8-byte MCAP magic"
        )),
        _ if &head != MAGIC => Some("it does not start with the MCAP magic".to_string()),
        _ => None,
    };
    if let Some(detail) = detail {
        return Err(FormatError::NotMcap { path: name, detail });
    }
    if kind == crate::datadir::inputs::Kind::Stream {
        return Ok(Input::Stream(head.to_vec(), file));
    }
    file.rewind().map_err(io)?;
    Ok(Input::File(file))
}

/// Copies `file` (opened from `input`) to a verified temporary file renamed over
/// `output`. The new file gets `mode` (the original's, in place) or, like every file
/// stagecal creates, [`crate::datadir::FILE_MODE`] less the umask.
fn recover_to(
    input: &Path,
    file: impl Read,
    len: Option<u64>,
    output: &Path,
    mode: Option<std::fs::Permissions>,
    written: Option<std::time::SystemTime>,
) -> Result<Recovery, FormatError> {
    let in_name = input.display().to_string();
    let out_name = output.display().to_string();
    let io = |source| FormatError::Io {
        path: out_name.clone(),
        source,
    };
    use crate::datadir::outputs::{self, Target};
    // A stream OUT (a device, a FIFO, stdout) is written in place once the copy
    // verified: the copy is made in the temporary directory, never beside the device.
    let target = outputs::target(output).map_err(|r| io(r.into()))?;
    let (resolved, temp_dir) = match &target {
        Target::File(p) => (p.clone(), None),
        Target::Stream(p) => (p.clone(), Some(std::env::temp_dir())),
    };
    let output = resolved.as_path();
    let dir = match (&temp_dir, output.parent()) {
        (Some(t), _) => t.as_path(),
        (None, Some(d)) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let stem = output
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // Removed on every early return (dropped); renamed over `output` at the end.
    let prefix = format!(".{stem}.");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".recovering");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(crate::datadir::FILE_MODE));
    }
    let tmp = builder.tempfile_in(dir).map_err(io)?;
    if let Some(mode) = mode {
        tmp.as_file().set_permissions(mode).map_err(io)?;
    }
    let tmp_name = tmp.path().display().to_string();
    let out = tmp.as_file().try_clone().map_err(io)?;
    let mut w = RecordingWriter::new(tmp_name.clone(), BufWriter::with_capacity(1 << 20, out))?;
    // The same bounded source as replay: no record longer than the file is buffered,
    // and every length inside a record is checked before it is parsed.
    let reader = super::reader::messages(BufReader::with_capacity(1 << 20, file), len);
    let mut kept = 0u64;
    let mut last = None;
    let mut problem = None;
    let mut damaged = false;
    let mut summary_damage = None;
    for m in reader {
        // A signal `stagecal recover` watches stops it here; the temporary file goes.
        if let Err(source) = crate::outcome::interrupted() {
            return Err(FormatError::Interrupted {
                path: in_name,
                source,
            });
        }
        match m {
            Ok(m) => {
                w.copy_message(&m)?;
                kept += 1;
                last = Some(m.log_time);
            }
            Err(super::reader::SourceError::Mcap(mcap::McapError::BadMagic)) if kept == 0 => {
                return Err(FormatError::NotMcap {
                    path: in_name,
                    detail: "it does not start with the MCAP magic".into(),
                })
            }
            // Every message was copied: the summary the copy gets is new.
            Err(super::reader::SourceError::Summary(detail)) => {
                summary_damage = Some(detail);
                break;
            }
            Err(e) => {
                damaged = !e.is_truncation();
                problem = Some(e.to_string());
                break;
            }
        }
    }
    if kept == 0 {
        // Damage before the first message is named, not called an empty file.
        return Err(match problem.filter(|_| damaged) {
            Some(detail) => FormatError::Corrupt {
                path: in_name,
                messages: 0,
                bytes: 0,
                detail,
            },
            None => FormatError::Empty { path: in_name },
        });
    }
    let (_, buf) = w.finish()?;
    let f = buf.into_inner().map_err(|e| io(e.into_error()))?;
    f.sync_all().map_err(io)?;
    drop(f);
    // Verify before replacing: the copy must have a summary counting what was kept.
    match read_summary(tmp.path())? {
        Some(s) if s.stats.as_ref().map(|st| st.message_count) == Some(kept) => {}
        _ => {
            return Err(io(std::io::Error::other(format!(
                "the recovered copy of {in_name} did not verify; {out_name} is left as it was"
            ))))
        }
    }
    if temp_dir.is_some() {
        let mut from = File::open(tmp.path()).map_err(io)?;
        let mut to = outputs::open_stream(output).map_err(io)?;
        std::io::copy(&mut from, &mut to)
            .and_then(|_| to.flush())
            .map_err(io)?;
        return Ok(Recovery {
            kept,
            last_log_time: last,
            input_problem: problem,
            damaged,
            summary_damage,
        });
    }
    // The copy keeps the modification time of what it was recovered from: that is when
    // its data was written, and the nightly report files a recording by it (a night's
    // crashed run recovered the next morning still belongs to that night).
    if let Some(t) = written {
        tmp.as_file().set_modified(t).map_err(io)?;
    }
    tmp.persist(output).map_err(|e| io(e.error))?;
    // The rename is durable once the directory is synced (best effort: not every
    // filesystem lets a directory be opened).
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(Recovery {
        kept,
        last_log_time: last,
        input_problem: problem,
        damaged,
        summary_damage,
    })
}
