//! Re-analysis of an archive (`stagecal reanalyze`): the recordings of every station,
//! shared among N shards by a stable assignment, each analysed as replay does and
//! written to the central store as a run of this analysis version.
//!
//! The archive is laid out as the daemons upload to it, `ROOT/<station>/<name>.mcap`:
//! a directory, or an object store's prefix ([`list_objects`]; each recording copied
//! to a temporary file while it is analysed). A recording goes to shard `hash(station/name) mod N`
//! (the first 8 bytes of its SHA-256: the same on every machine and every run), so a
//! Kubernetes Indexed Job's pods share the archive without talking to each other. The
//! analysis version is this code's version and a digest of the capture settings: a
//! recording already analysed at that version is skipped, so a shard killed half way
//! and run again finishes only what is missing, and each recording has one run per
//! version however often it is retried (the central store's unique index).

use crate::align::CaptureConfig;
use crate::store::central::{Central, CentralError};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Why a shard cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    /// `N` alone, and no `JOB_COMPLETION_INDEX`.
    #[error("{given:?} gives no shard index: write I/N, or set JOB_COMPLETION_INDEX")]
    NoIndex {
        /// What was given.
        given: String,
    },
    /// Not numbers, or not `0 <= I < N`.
    #[error("{given:?} (index {index:?}) is not a shard I/N with 0 <= I < N and N >= 1")]
    Bad {
        /// What was given.
        given: String,
        /// The index it came to.
        index: String,
    },
}

/// One shard of N: `index` in `0..count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard.
    pub index: u64,
    /// How many there are.
    pub count: u64,
}

impl Shard {
    /// The whole archive.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// `I/N`, or `N` alone with `I` from `job_index` (what a Kubernetes Indexed Job
    /// sets in `JOB_COMPLETION_INDEX`).
    pub fn parse(s: &str, job_index: Option<&str>) -> Result<Shard, ShardError> {
        let (i, n) = match s.split_once('/') {
            Some((i, n)) => (i.to_string(), n),
            None => match job_index {
                Some(i) => (i.to_string(), s),
                None => return Err(ShardError::NoIndex { given: s.into() }),
            },
        };
        let bad = || ShardError::Bad {
            given: s.into(),
            index: i.clone(),
        };
        let index: u64 = i.trim().parse().map_err(|_| bad())?;
        let count: u64 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// Whether the recording `key` (`station/name`) is this shard's.
    pub fn holds(&self, key: &str) -> bool {
        let digest = Sha256::digest(key.as_bytes());
        let mut first = [0u8; 8];
        first.copy_from_slice(&digest[..8]);
        u64::from_be_bytes(first) % self.count == self.index
    }
}

/// A recording of the archive.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Archived {
    /// The station (its directory's name).
    pub station: String,
    /// The file name.
    pub name: String,
    /// The file (for a recording of an object store: where its copy goes).
    pub path: PathBuf,
    /// The object of an object store's archive (`None`: a local file).
    pub object: Option<String>,
}

impl Archived {
    /// `station/name`, the key of its shard.
    pub fn key(&self) -> String {
        format!("{}/{}", self.station, self.name)
    }
}

/// The analysis version of this code with `capture`: `VERSION+DIGEST`, DIGEST the first
/// 8 bytes of the SHA-256 of the capture settings' JSON, in hex.
pub fn analysis_version(capture: &CaptureConfig) -> String {
    // A capture config is plain numbers: serialising cannot fail.
    let json = serde_json::to_vec(capture).unwrap_or_default();
    let d = Sha256::digest(&json);
    let hex = crate::datadir::inputs::hex(&d[..8]);
    format!("{}+{hex}", env!("CARGO_PKG_VERSION"))
}

/// The software a certificate names for an analysis with `capture`: `stagecal VERSION
/// (analysis VERSION+DIGEST)`, which `verify` compares with the one it states.
pub fn software(capture: &CaptureConfig) -> String {
    format!(
        "stagecal {} (analysis {})",
        env!("CARGO_PKG_VERSION"),
        analysis_version(capture)
    )
}

/// The archive's recordings, by station and name, and what in it is not a recording
/// of a station (a file beside the station directories, a directory whose name is not
/// a station id), one sentence each.
pub fn list(root: &Path) -> std::io::Result<(Vec<Archived>, Vec<String>)> {
    let mut found = Vec::new();
    let mut problems = Vec::new();
    let mut stations: Vec<_> = std::fs::read_dir(root)?.collect::<Result<_, _>>()?;
    stations.sort_by_key(|e| e.file_name());
    for st in stations {
        let name = st.file_name().to_string_lossy().into_owned();
        // Not followed: a link could lead out of the archive or twice into it.
        let kind = st.file_type()?;
        if !kind.is_dir() {
            problems.push(format!(
                "{}: not a station directory (the archive holds <station>/<name>.mcap)",
                st.path().display()
            ));
            continue;
        }
        if crate::store::StationId::new(&name).is_err() {
            problems.push(format!("{}: not a station id", st.path().display()));
            continue;
        }
        let mut files: Vec<_> = std::fs::read_dir(st.path())?.collect::<Result<_, _>>()?;
        files.sort_by_key(|e| e.file_name());
        for f in files {
            let file = f.file_name().to_string_lossy().into_owned();
            if f.file_type()?.is_file() && file.ends_with(".mcap") {
                found.push(Archived {
                    station: name.clone(),
                    name: file,
                    path: f.path(),
                    object: None,
                });
            }
        }
    }
    Ok((found, problems))
}

/// The recordings of an object store's archive (`PREFIX/<station>/<name>.mcap`), and
/// the folders whose name is not a station id, one sentence each. Each is copied to
/// `copies` when its turn comes ([`run`]).
pub fn list_objects(
    archive: &crate::archive::Archive,
    copies: &Path,
) -> Result<(Vec<Archived>, Vec<String>), crate::archive::ArchiveError> {
    let rt = crate::archive::runtime()?;
    let mut found = Vec::new();
    let mut problems = Vec::new();
    for (station, name) in rt.block_on(archive.recordings())? {
        let key = archive.key(&station, &name);
        if crate::store::StationId::new(&station).is_err() {
            problems.push(format!("{}: not a station id", archive.shown(&key)));
            continue;
        }
        found.push(Archived {
            path: copies.join(format!("{station}--{name}")),
            object: Some(key.to_string()),
            station,
            name,
        });
    }
    Ok((found, problems))
}

/// What one shard did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    /// Recordings of this shard.
    pub assigned: usize,
    /// Analysed and written now.
    pub analysed: usize,
    /// Already analysed at this version (skipped).
    pub skipped: usize,
    /// Bytes of the recordings analysed now.
    pub bytes: u64,
    /// Recorded seconds of the runs analysed now.
    pub recorded_s: f64,
    /// Those that could not be analysed, each with why.
    pub failures: Vec<String>,
}

/// Analyses `shard`'s share of `recordings` into `central` at `version`; `done` is
/// told after each recording (for a progress bar), `now_ns` gives each run's time. A
/// recording of an object store (`archive`) is copied, read and removed, one at a time.
#[allow(clippy::too_many_arguments)]
pub fn run(
    recordings: &[Archived],
    shard: Shard,
    capture: &CaptureConfig,
    version: &str,
    central: &mut Central,
    archive: Option<&crate::archive::Archive>,
    now_ns: &dyn Fn() -> u64,
    done: &dyn Fn(&Archived),
) -> Result<Summary, CentralError> {
    let mut s = Summary::default();
    let rt = match archive {
        Some(_) => crate::archive::runtime().ok(),
        None => None,
    };
    for rec in recordings.iter().filter(|r| shard.holds(&r.key())) {
        s.assigned += 1;
        if central.has_analysis(&rec.station, &rec.name, version)? {
            s.skipped += 1;
            done(rec);
            continue;
        }
        // The object's copy, removed when this recording is done.
        let _copy = match (&rec.object, archive, &rt) {
            (Some(key), Some(a), Some(rt)) => {
                let key = object_store::path::Path::from(key.as_str());
                match rt.block_on(a.download(&key, &rec.path)) {
                    Ok(_) => Some(Removed(&rec.path)),
                    Err(e) => {
                        let _ = std::fs::remove_file(&rec.path);
                        s.failures
                            .push(format!("{}: {}", rec.key(), crate::outcome::sentence(&e)));
                        done(rec);
                        continue;
                    }
                }
            }
            (Some(_), _, _) => {
                s.failures.push(format!(
                    "{}: the object store's client could not start",
                    rec.key()
                ));
                done(rec);
                continue;
            }
            _ => None,
        };
        let stamp = match crate::run::stored::FileStamp::read(&rec.path) {
            Ok(st) => st,
            Err(e) => {
                s.failures.push(format!("{}: {e}", rec.key()));
                done(rec);
                continue;
            }
        };
        match super::replay::replay_file(&rec.path, capture, &|_| {}) {
            Ok(mut run) => {
                // The run names the recording as the archive does, not by the path
                // this machine read it from.
                run.recording = rec.name.clone();
                let row = crate::run::stored::row(&rec.name, stamp, now_ns(), &run);
                if central.put_analysis(&rec.station, &row, version)? {
                    s.analysed += 1;
                    s.bytes += stamp.size;
                    s.recorded_s += run
                        .coverage
                        .as_ref()
                        .and_then(|c| c.duration_s)
                        .unwrap_or(0.0);
                } else {
                    s.skipped += 1;
                }
            }
            Err(e) => s
                .failures
                .push(format!("{}: {}", rec.key(), crate::outcome::sentence(&e))),
        }
        done(rec);
    }
    Ok(s)
}

/// A copy removed on drop.
struct Removed<'a>(&'a Path);

impl Drop for Removed<'_> {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shard_is_i_of_n_or_n_with_the_job_index() {
        assert_eq!(Shard::parse("2/5", None), Ok(Shard { index: 2, count: 5 }));
        assert_eq!(
            Shard::parse("5", Some("4")),
            Ok(Shard { index: 4, count: 5 })
        );
        assert_eq!(Shard::parse("0/1", Some("9")), Ok(Shard::ALL));
        for (bad, job) in [
            ("5/5", None),
            ("0/0", None),
            ("-1/3", None),
            ("a/3", None),
            ("3", None),
            ("3", Some("3")),
            ("3", Some("x")),
        ] {
            assert!(Shard::parse(bad, job).is_err(), "{bad} {job:?}");
        }
    }

    #[test]
    fn every_recording_goes_to_exactly_one_shard_and_always_the_same() {
        let keys: Vec<String> = (0..200)
            .map(|i| format!("bench-{}/r{i}.mcap", i % 7))
            .collect();
        let n = 4;
        let mut sizes = [0usize; 4];
        for k in &keys {
            let holders: Vec<u64> = (0..n)
                .filter(|&i| Shard { index: i, count: n }.holds(k))
                .collect();
            assert_eq!(holders.len(), 1, "{k}");
            sizes[holders[0] as usize] += 1;
        }
        // Spread: none empty, none with more than half.
        assert!(sizes.iter().all(|&s| s > 0 && s < 100), "{sizes:?}");
        // Stable: the assignment of a known key, worked out from its SHA-256.
        let d = Sha256::digest(b"bench-1/r1.mcap");
        let want = u64::from_be_bytes(d[..8].try_into().unwrap()) % 4;
        assert!(Shard {
            index: want,
            count: 4
        }
        .holds("bench-1/r1.mcap"));
    }

    #[test]
    fn the_analysis_version_follows_the_capture_settings() {
        let a = analysis_version(&CaptureConfig::default());
        assert!(
            a.starts_with(concat!(env!("CARGO_PKG_VERSION"), "+")),
            "{a}"
        );
        assert_eq!(a.len(), env!("CARGO_PKG_VERSION").len() + 1 + 16);
        assert_eq!(a, analysis_version(&CaptureConfig::default()));
        let other = CaptureConfig {
            band_um: CaptureConfig::default().band_um * 2.0,
            ..CaptureConfig::default()
        };
        assert_ne!(a, analysis_version(&other));
    }

    #[test]
    fn the_archive_lists_station_directories_and_says_what_else_it_holds() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(d.path().join("bench-1")).unwrap();
        std::fs::create_dir_all(d.path().join("bad id")).unwrap();
        std::fs::write(d.path().join("bench-1/b.mcap"), b"x").unwrap();
        std::fs::write(d.path().join("bench-1/a.mcap"), b"x").unwrap();
        std::fs::write(d.path().join("bench-1/notes.txt"), b"x").unwrap();
        std::fs::write(d.path().join("loose.mcap"), b"x").unwrap();
        let (found, problems) = list(d.path()).unwrap();
        let keys: Vec<String> = found.iter().map(Archived::key).collect();
        assert_eq!(keys, ["bench-1/a.mcap", "bench-1/b.mcap"]);
        assert_eq!(problems.len(), 2, "{problems:?}");
        assert!(problems[0].contains("bad id") && problems[0].contains("not a station id"));
        assert!(problems[1].contains("loose.mcap"));
    }
}
