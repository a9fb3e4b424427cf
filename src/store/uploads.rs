//! The recordings' uploads to the archive: a queue in the station's own database, so
//! that an upload the object store refused (down, unreachable, credentials rejected)
//! is tried again after a restart or `kill -9`, and a record of what was verified
//! there, without which no local copy is ever removed.
//!
//! A recording is queued once it is final (its session ended, or recovery rewrote it);
//! the uploader (`crate::archive::upload`) takes the oldest pending one, uploads it,
//! reads it back and keeps here the size, SHA-256 and modification time it verified.
//! The local copy may go (`keep_local_days`) only while it still has that size and
//! time and the object is still there.

use super::{sql, Backlog, Store, StoreError};
use rusqlite::{params, OptionalExtension};

/// What the archive was verified to hold of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Verified {
    /// The object's (and the local file's) length, bytes.
    pub size: u64,
    /// Its SHA-256, 64 lower-case hex digits, of the bytes read back from the archive.
    pub sha256: String,
    /// The local file's modification time at the upload, ns since the Unix epoch.
    pub mtime_ns: i64,
    /// The object's location in the archive (`<prefix>/<station>/<recording>`).
    pub object: String,
    /// When the upload was verified, ns since the Unix epoch.
    pub at_ns: u64,
}

/// One recording's upload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Upload {
    /// The recording's file name in the recordings directory.
    pub recording: String,
    /// When it was queued, ns since the Unix epoch.
    pub queued_ns: u64,
    /// Attempts that failed.
    pub attempts: u64,
    /// Why the last attempt failed.
    pub last_error: Option<String>,
    /// What the archive was verified to hold (`None`: not yet).
    pub verified: Option<Verified>,
    /// When the local copy was removed (`keep_local_days`).
    pub removed_ns: Option<u64>,
    /// When the local file was found gone before its upload.
    pub gone_ns: Option<u64>,
    /// Whether this data directory began writing the object (an object at the key is
    /// then its own unfinished upload, not another's).
    pub started: bool,
}

const COLUMNS: &str = "recording, queued_ns, attempts, last_error, size, sha256, mtime_ns, \
                       object, verified_ns, removed_ns, gone_ns, started";

fn decode(r: &rusqlite::Row<'_>) -> rusqlite::Result<Upload> {
    let ns = |v: Option<i64>| v.map(|v| u64::try_from(v).unwrap_or(0));
    let verified = match (
        r.get::<_, Option<i64>>(4)?,
        r.get::<_, Option<String>>(5)?,
        r.get::<_, Option<i64>>(6)?,
        r.get::<_, Option<String>>(7)?,
        r.get::<_, Option<i64>>(8)?,
    ) {
        (Some(size), Some(sha256), Some(mtime_ns), Some(object), Some(at)) => Some(Verified {
            size: u64::try_from(size).unwrap_or(0),
            sha256,
            mtime_ns,
            object,
            at_ns: u64::try_from(at).unwrap_or(0),
        }),
        _ => None,
    };
    Ok(Upload {
        recording: r.get(0)?,
        queued_ns: ns(r.get(1)?).unwrap_or(0),
        attempts: ns(r.get(2)?).unwrap_or(0),
        last_error: r.get(3)?,
        verified,
        removed_ns: ns(r.get(9)?),
        gone_ns: ns(r.get(10)?),
        started: r.get::<_, i64>(11)? != 0,
    })
}

fn i64_of(v: u64) -> i64 {
    i64::try_from(v).unwrap_or(i64::MAX)
}

impl Store {
    /// Queues `recording` for the archive; `false` when it already was (an upload is
    /// never queued twice, nor again once verified).
    pub fn queue_upload(&self, recording: &str, at_ns: u64) -> Result<bool, StoreError> {
        let n = self
            .conn()
            .execute(
                "INSERT INTO uploads (recording, queued_ns) VALUES (?1, ?2)
                 ON CONFLICT (recording) DO NOTHING",
                params![recording, i64_of(at_ns)],
            )
            .map_err(sql("queue an upload"))?;
        Ok(n == 1)
    }

    /// The oldest pending upload.
    pub fn next_upload(&self) -> Result<Option<Upload>, StoreError> {
        self.conn()
            .query_row(
                &format!(
                    "SELECT {COLUMNS} FROM uploads
                     WHERE verified_ns IS NULL AND gone_ns IS NULL
                     ORDER BY queued_ns, rowid LIMIT 1"
                ),
                [],
                decode,
            )
            .optional()
            .map_err(sql("read the uploads"))
    }

    /// One recording's upload, pending or done.
    pub fn upload(&self, recording: &str) -> Result<Option<Upload>, StoreError> {
        self.conn()
            .query_row(
                &format!("SELECT {COLUMNS} FROM uploads WHERE recording = ?1"),
                [recording],
                decode,
            )
            .optional()
            .map_err(sql("read the uploads"))
    }

    /// This data directory begins writing the recording's object.
    pub fn upload_started(&self, recording: &str) -> Result<(), StoreError> {
        self.conn()
            .execute(
                "UPDATE uploads SET started = 1 WHERE recording = ?1",
                [recording],
            )
            .map_err(sql("write the uploads"))?;
        Ok(())
    }

    /// Counts a failed attempt and keeps why.
    pub fn upload_failed(&self, recording: &str, why: &str) -> Result<(), StoreError> {
        self.conn()
            .execute(
                "UPDATE uploads SET attempts = attempts + 1, last_error = ?2 WHERE recording = ?1",
                params![recording, why],
            )
            .map_err(sql("write the uploads"))?;
        Ok(())
    }

    /// Keeps what the archive was verified to hold; the upload is done.
    pub fn upload_verified(&self, recording: &str, v: &Verified) -> Result<(), StoreError> {
        self.conn()
            .execute(
                "UPDATE uploads SET size = ?2, sha256 = ?3, mtime_ns = ?4, object = ?5,
                     verified_ns = ?6, last_error = NULL
                 WHERE recording = ?1",
                params![
                    recording,
                    i64_of(v.size),
                    v.sha256,
                    v.mtime_ns,
                    v.object,
                    i64_of(v.at_ns)
                ],
            )
            .map_err(sql("write the uploads"))?;
        Ok(())
    }

    /// Not yet: to the back of the queue with why (a writer still holds the file).
    pub fn upload_later(&self, recording: &str, at_ns: u64, why: &str) -> Result<(), StoreError> {
        self.conn()
            .execute(
                "UPDATE uploads SET queued_ns = ?2, last_error = ?3 WHERE recording = ?1",
                params![recording, i64_of(at_ns), why],
            )
            .map_err(sql("write the uploads"))?;
        Ok(())
    }

    /// Out of the queue, not uploaded: the file is not a complete recording (a crash or
    /// a full disk cut it short). Recovery makes it whole, and the next start's sweep
    /// queues it again.
    pub fn upload_dequeue(&self, recording: &str) -> Result<(), StoreError> {
        self.conn()
            .execute(
                "DELETE FROM uploads WHERE recording = ?1 AND verified_ns IS NULL",
                [recording],
            )
            .map_err(sql("write the uploads"))?;
        Ok(())
    }

    /// The local file disappeared before its upload: nothing is left to send.
    pub fn upload_gone(&self, recording: &str, at_ns: u64) -> Result<(), StoreError> {
        self.conn()
            .execute(
                "UPDATE uploads SET gone_ns = ?2 WHERE recording = ?1",
                params![recording, i64_of(at_ns)],
            )
            .map_err(sql("write the uploads"))?;
        Ok(())
    }

    /// Back to pending: the local file changed since its upload, or the archive no
    /// longer holds what was verified.
    pub fn upload_again(&self, recording: &str, why: &str) -> Result<(), StoreError> {
        self.conn()
            .execute(
                "UPDATE uploads SET verified_ns = NULL, last_error = ?2 WHERE recording = ?1",
                params![recording, why],
            )
            .map_err(sql("write the uploads"))?;
        Ok(())
    }

    /// Verified uploads whose local copy is still there and was last modified before
    /// `mtime_before_ns`, oldest first.
    pub fn uploads_to_remove(&self, mtime_before_ns: i64) -> Result<Vec<Upload>, StoreError> {
        let conn = self.conn();
        let mut stmt = conn
            .prepare(&format!(
                "SELECT {COLUMNS} FROM uploads
                 WHERE verified_ns IS NOT NULL AND removed_ns IS NULL AND mtime_ns < ?1
                 ORDER BY mtime_ns, rowid"
            ))
            .map_err(sql("read the uploads"))?;
        let rows = stmt
            .query_map([mtime_before_ns], decode)
            .map_err(sql("read the uploads"))?;
        rows.collect::<Result<_, _>>()
            .map_err(sql("read the uploads"))
    }

    /// The local copy was removed.
    pub fn upload_removed(&self, recording: &str, at_ns: u64) -> Result<(), StoreError> {
        self.conn()
            .execute(
                "UPDATE uploads SET removed_ns = ?2 WHERE recording = ?1",
                params![recording, i64_of(at_ns)],
            )
            .map_err(sql("write the uploads"))?;
        Ok(())
    }

    /// Uploads pending, and the oldest one's queue time.
    pub fn upload_backlog(&self) -> Result<Backlog, StoreError> {
        self.read()
            .query_row(
                "SELECT count(*), min(queued_ns) FROM uploads
                 WHERE verified_ns IS NULL AND gone_ns IS NULL",
                [],
                |r| {
                    Ok(Backlog {
                        depth: u64::try_from(r.get::<_, i64>(0)?).unwrap_or(0),
                        oldest_ns: r
                            .get::<_, Option<i64>>(1)?
                            .map(|v| u64::try_from(v).unwrap_or(0)),
                    })
                },
            )
            .map_err(sql("read the uploads"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn verified(size: u64, mtime_ns: i64) -> Verified {
        Verified {
            size,
            sha256: "ab".repeat(32),
            mtime_ns,
            object: "lab/bench-1/a.mcap".into(),
            at_ns: 9,
        }
    }

    #[test]
    fn uploads_go_oldest_first_once_each_and_leave_the_queue_when_verified() {
        let s = Store::open_in_memory().unwrap();
        assert!(s.queue_upload("b.mcap", 20).unwrap());
        assert!(s.queue_upload("a.mcap", 10).unwrap());
        assert!(!s.queue_upload("a.mcap", 30).unwrap(), "queued once");
        assert_eq!(
            s.upload_backlog().unwrap(),
            Backlog {
                depth: 2,
                oldest_ns: Some(10)
            }
        );
        let next = s.next_upload().unwrap().unwrap();
        assert_eq!((next.recording.as_str(), next.queued_ns), ("a.mcap", 10));
        s.upload_failed("a.mcap", "refused").unwrap();
        s.upload_failed("a.mcap", "refused again").unwrap();
        let a = s.upload("a.mcap").unwrap().unwrap();
        assert_eq!(
            (a.attempts, a.last_error.as_deref()),
            (2, Some("refused again"))
        );
        assert_eq!(
            s.next_upload().unwrap().unwrap().recording,
            "a.mcap",
            "a failure keeps its place"
        );
        s.upload_verified("a.mcap", &verified(100, 5)).unwrap();
        let a = s.upload("a.mcap").unwrap().unwrap();
        assert_eq!(a.verified, Some(verified(100, 5)));
        assert_eq!(a.last_error, None);
        assert!(
            !s.queue_upload("a.mcap", 40).unwrap(),
            "not again once verified"
        );
        assert_eq!(s.next_upload().unwrap().unwrap().recording, "b.mcap");
        s.upload_gone("b.mcap", 50).unwrap();
        assert_eq!(s.next_upload().unwrap(), None);
        assert_eq!(s.upload_backlog().unwrap(), Backlog::default());
    }

    #[test]
    fn a_deferred_upload_goes_to_the_back_and_an_incomplete_one_leaves_the_queue() {
        let s = Store::open_in_memory().unwrap();
        s.queue_upload("held.mcap", 1).unwrap();
        s.queue_upload("next.mcap", 2).unwrap();
        s.upload_later("held.mcap", 10, "a writer holds it")
            .unwrap();
        assert_eq!(s.next_upload().unwrap().unwrap().recording, "next.mcap");
        s.upload_dequeue("next.mcap").unwrap();
        assert_eq!(s.upload("next.mcap").unwrap(), None);
        assert!(
            s.queue_upload("next.mcap", 11).unwrap(),
            "queued again later"
        );
        let held = s.upload("held.mcap").unwrap().unwrap();
        assert_eq!(
            (held.queued_ns, held.last_error.as_deref()),
            (10, Some("a writer holds it"))
        );
        // A verified upload is never dequeued.
        s.upload_verified("held.mcap", &verified(1, 1)).unwrap();
        s.upload_dequeue("held.mcap").unwrap();
        assert!(s.upload("held.mcap").unwrap().unwrap().verified.is_some());
    }

    #[test]
    fn only_verified_and_old_enough_local_copies_are_offered_for_removal() {
        let s = Store::open_in_memory().unwrap();
        for (name, q) in [("old.mcap", 1), ("new.mcap", 2), ("pending.mcap", 3)] {
            s.queue_upload(name, q).unwrap();
        }
        s.upload_verified("old.mcap", &verified(1, 100)).unwrap();
        s.upload_verified("new.mcap", &verified(1, 300)).unwrap();
        let names = |v: Vec<Upload>| v.into_iter().map(|u| u.recording).collect::<Vec<_>>();
        assert_eq!(names(s.uploads_to_remove(200).unwrap()), ["old.mcap"]);
        assert_eq!(
            names(s.uploads_to_remove(301).unwrap()),
            ["old.mcap", "new.mcap"]
        );
        s.upload_removed("old.mcap", 400).unwrap();
        assert_eq!(names(s.uploads_to_remove(i64::MAX).unwrap()), ["new.mcap"]);
        s.upload_again("new.mcap", "the object is gone").unwrap();
        assert!(s.uploads_to_remove(i64::MAX).unwrap().is_empty());
        assert_eq!(
            s.next_upload().unwrap().unwrap().recording,
            "new.mcap",
            "pending again, before a younger one"
        );
    }
}
