//! The recordings directory as `GET /api/v1/recordings` lists it: each recording with
//! its dates (the header's `started_ns`, the file's modification time), newest first,
//! and the session headers read for it, kept per file ([`Headers`]) so that a console
//! polling the list reads each file's first chunk once, not at every poll.

use crate::model::Session;
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// The session headers read so far, by file name, each with the size and modification
/// time it was read at: a file that changed (a recording still being written) is read
/// again.
#[derive(Default)]
pub struct Headers(Mutex<HashMap<String, Read>>);

/// A header as read: the file's size and modification time then, and the header.
type Read = (u64, u64, Option<Arc<Session>>);

impl Headers {
    /// The header of `path` (named `name` in the recordings directory) at size `len`
    /// and modification time `mtime_ns`; `None` when it has none that can be read.
    pub fn get(&self, path: &Path, name: &str, len: u64, mtime_ns: u64) -> Option<Arc<Session>> {
        if let Some((l, m, h)) = crate::sync::lock(&self.0, "recording headers").get(name) {
            if (*l, *m) == (len, mtime_ns) {
                return h.clone();
            }
        }
        let header = crate::format::info::read_header(path)
            .ok()
            .flatten()
            .map(Arc::new);
        crate::sync::lock(&self.0, "recording headers")
            .insert(name.to_string(), (len, mtime_ns, header.clone()));
        header
    }

    /// Forgets the files not in `names` (removed from the directory).
    fn keep_only(&self, names: &[String]) {
        crate::sync::lock(&self.0, "recording headers").retain(|k, _| names.contains(k));
    }
}

/// One entry of the list.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Recording {
    /// The file name.
    pub name: String,
    /// Its size, bytes.
    pub bytes: u64,
    /// A footer and at least one message.
    pub complete: bool,
    /// The header's `started_ns` (sample 0, host time, ns since the Unix epoch, UTC);
    /// `None` without a readable header.
    pub started_ns: Option<u64>,
    /// The file's modification time, ns since the Unix epoch.
    pub modified_ns: u64,
    /// The header's session id.
    pub session_id: Option<String>,
    /// The header's program (name, and its plan when the writer gave one).
    pub program: Option<crate::model::ProgramInfo>,
}

impl Recording {
    /// The time the list is ordered by: the recording's start, else the file's
    /// modification time.
    fn when(&self) -> u64 {
        self.started_ns.unwrap_or(self.modified_ns)
    }
}

/// Orders `list` newest first: by start (a recording without a readable header by its
/// modification time), equal times by name, the later name first.
pub fn newest_first(list: &mut [Recording]) {
    list.sort_by(|a, b| b.when().cmp(&a.when()).then_with(|| b.name.cmp(&a.name)));
}

/// The `*.mcap` regular files of `dir`, newest first.
pub fn list(dir: &Path, headers: &Headers) -> std::io::Result<Vec<Recording>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir)?.filter_map(|e| e.ok()) {
        let p = e.path();
        // Only regular files: a FIFO named *.mcap would park this thread for ever; a
        // symbolic link is not listed, as the download route does not serve it.
        if p.extension().is_none_or(|x| x != "mcap") || !crate::datadir::inputs::is_own_regular(&p)
        {
            continue;
        }
        let meta = e.metadata()?;
        let name = e.file_name().to_string_lossy().into_owned();
        // As `info` says complete: a footer and at least one message (a session that
        // ended before any data wrote a whole but empty file).
        let complete = crate::format::info::read_summary(&p)
            .ok()
            .flatten()
            .is_some_and(|s| s.stats.is_none_or(|st| st.message_count > 0));
        let modified_ns = crate::datadir::inputs::mtime_ns(&meta);
        let header = headers.get(&p, &name, meta.len(), modified_ns);
        out.push(Recording {
            bytes: meta.len(),
            complete,
            started_ns: header.as_ref().map(|h| h.started_ns),
            modified_ns,
            session_id: header.as_ref().map(|h| h.session_id.clone()),
            program: header.as_ref().and_then(|h| h.program.clone()),
            name,
        });
    }
    headers.keep_only(&out.iter().map(|r| r.name.clone()).collect::<Vec<_>>());
    newest_first(&mut out);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(name: &str, started: Option<u64>, modified: u64) -> Recording {
        Recording {
            name: name.into(),
            bytes: 1,
            complete: true,
            started_ns: started,
            modified_ns: modified,
            session_id: None,
            program: None,
        }
    }

    /// By start, newest first; a file without a header by its modification time among
    /// them; equal times by name.
    #[test]
    fn the_list_is_newest_first() {
        let mut l = vec![
            rec("a.mcap", Some(10), 99),
            rec("b.mcap", Some(30), 1),
            rec("c.mcap", None, 20),
            rec("d.mcap", Some(30), 5),
        ];
        newest_first(&mut l);
        let names: Vec<_> = l.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["d.mcap", "b.mcap", "c.mcap", "a.mcap"]);
    }
}
