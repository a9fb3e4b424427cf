//! Recordings in object storage: `[archive] url` (`s3://BUCKET/PREFIX` on any
//! S3-compatible store, or `file:///PATH`), through the `object_store` crate.
//!
//! Owns: the archive's URL and its rules ([`ArchiveUrl`]), the object-store client
//! ([`Archive`]: credentials and endpoint from the standard `AWS_*` variables), the
//! upload of a file with its read-back check ([`Archive::upload_file`]: size and SHA-256
//! of the bytes the store returns compared with those sent), the station daemon's
//! uploader ([`upload`]) and the commands' `s3://`/`file://` inputs ([`fetch`]).
//!
//! Must not touch: the analysis, and the station's database other than through
//! [`crate::store::Store`]'s upload queue. Objects are read and written in ranges of
//! [`PART`] bytes, so memory stays flat in a recording's length.

pub mod fetch;
pub mod upload;

use crate::datadir::inputs::hex;
use object_store::path::Path as ObjectPath;
use object_store::{ObjectStore, WriteMultipart};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

/// The length of each part uploaded and of each range read (S3's smallest multipart
/// part is 5 MiB).
pub const PART: usize = 8 << 20;

/// Parts of one upload in flight at once.
const IN_FLIGHT: usize = 2;

/// One request's limit: a part of [`PART`] bytes at 70 kB/s.
const REQUEST_TIMEOUT: &str = "120s";

/// `[archive]`: where finished recordings are kept besides the station's recordings
/// directory.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArchiveConfig {
    /// Unset: the recordings directory only. `s3://BUCKET/PREFIX` or `file:///PATH`:
    /// each finished recording is uploaded to `PREFIX/<station>/<recording>` with its
    /// report beside it, and verified.
    pub url: Option<String>,
    /// Days a recording is kept in the recordings directory after it was last written,
    /// once its upload verified (unset: for ever). Never removed before.
    pub keep_local_days: Option<f64>,
}

impl ArchiveConfig {
    /// The archive `url` names (`None`: none) and checks `keep_local_days`.
    pub fn target(&self) -> Result<Option<ArchiveUrl>, ArchiveError> {
        if let Some(d) = self.keep_local_days {
            if !d.is_finite() || d < 0.0 {
                return Err(ArchiveError::KeepDays { days: d });
            }
            if self.url.is_none() {
                return Err(ArchiveError::KeepWithoutArchive);
            }
        }
        self.url.as_deref().map(ArchiveUrl::parse).transpose()
    }

    /// How long a verified recording stays local (`None`: for ever).
    pub fn keep_local(&self) -> Option<Duration> {
        self.keep_local_days
            .map(|d| Duration::from_secs_f64((d * 86_400.0).min(1e15)))
    }
}

/// An archive's location.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ArchiveUrl {
    /// An S3-compatible bucket and a key prefix (no leading or trailing `/`; empty: the
    /// bucket's root).
    S3 {
        /// The bucket.
        bucket: String,
        /// The key prefix.
        prefix: String,
    },
    /// A local directory (absolute).
    File {
        /// The directory.
        root: PathBuf,
    },
}

/// What goes wrong with an archive.
#[derive(Debug, thiserror::Error)]
pub enum ArchiveError {
    /// The URL cannot be used.
    #[error("archive url {url:?}: {why}")]
    BadUrl {
        /// The URL as given.
        url: String,
        /// The rule it breaks.
        why: &'static str,
    },
    /// `keep_local_days` out of range.
    #[error("archive.keep_local_days {days}: must be a number of days of 0 or more")]
    KeepDays {
        /// The value.
        days: f64,
    },
    /// `keep_local_days` with nowhere to keep the recordings.
    #[error("archive.keep_local_days needs archive.url: a recording is removed locally only once its upload verified")]
    KeepWithoutArchive,
    /// The object store refused or failed.
    #[error("archive {at}: {source}")]
    Store {
        /// The archive or the object.
        at: String,
        /// The client's error.
        #[source]
        source: object_store::Error,
    },
    /// A local file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// What the archive returned is not what was sent.
    #[error("archive {object}: the upload did not verify: {why}")]
    Mismatch {
        /// The object.
        object: String,
        /// Sizes or digests.
        why: String,
    },
    /// The archive holds another object under the key (another data directory under
    /// the same station id, or a recording of the same name uploaded before).
    #[error("archive {object}: it already holds a different object of {size} bytes there (another data directory under this station id?); the recording is kept here and not uploaded over it")]
    Occupied {
        /// The object.
        object: String,
        /// Its size.
        size: u64,
    },
    /// The local file changed while it was uploaded.
    #[error("{path}: the file changed while it was uploaded")]
    Changed {
        /// The file.
        path: String,
    },
    /// The runtime of the client could not start.
    #[error("cannot start the object store's client: {0}")]
    Runtime(#[source] std::io::Error),
}

/// A bucket name as S3 allows it: 3 to 63 of `a-z 0-9 . -`, starting and ending with a
/// letter or digit.
fn bucket_ok(b: &str) -> bool {
    let edge = |c: Option<char>| c.is_some_and(|c| c.is_ascii_lowercase() || c.is_ascii_digit());
    (3..=63).contains(&b.len())
        && b.bytes()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == b'.' || c == b'-')
        && edge(b.chars().next())
        && edge(b.chars().last())
}

/// A key prefix's parts: no empty, `.` or `..` part, no control character.
fn prefix_ok(p: &str) -> bool {
    p.is_empty()
        || p.split('/').all(|part| {
            !part.is_empty() && part != "." && part != ".." && !part.chars().any(char::is_control)
        })
}

impl ArchiveUrl {
    /// Parses `s3://BUCKET[/PREFIX]` or `file:///ABSOLUTE/PATH` (the scheme in any case).
    pub fn parse(url: &str) -> Result<ArchiveUrl, ArchiveError> {
        // A URL with a user or password in it is shown without them.
        let bad = |why| ArchiveError::BadUrl {
            url: crate::store::station::redact(url),
            why,
        };
        let (scheme, rest) = url
            .split_once("://")
            .ok_or_else(|| bad("expected s3://BUCKET/PREFIX or file:///PATH"))?;
        if rest.contains(['?', '#']) {
            return Err(bad(
                "a query or fragment is not part of an archive's location",
            ));
        }
        match scheme.to_ascii_lowercase().as_str() {
            "s3" => {
                let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
                if !bucket_ok(bucket) {
                    return Err(bad(
                        "the bucket must be 3 to 63 of a-z, 0-9, '.' and '-', starting and ending with a letter or digit",
                    ));
                }
                let prefix = prefix.trim_end_matches('/');
                if !prefix_ok(prefix) {
                    return Err(bad(
                        "the prefix must not have empty, '.' or '..' parts or control characters",
                    ));
                }
                Ok(ArchiveUrl::S3 {
                    bucket: bucket.to_string(),
                    prefix: prefix.to_string(),
                })
            }
            "file" => {
                let path = rest
                    .strip_prefix("localhost")
                    .unwrap_or(rest)
                    .trim_end_matches('/');
                if !rest.starts_with('/') && !rest.starts_with("localhost/") {
                    return Err(bad("a file URL names an absolute path: file:///PATH"));
                }
                let path = if path.is_empty() { "/" } else { path };
                if !prefix_ok(path.trim_start_matches('/')) {
                    return Err(bad(
                        "the path must not have empty, '.' or '..' parts or control characters",
                    ));
                }
                Ok(ArchiveUrl::File {
                    root: PathBuf::from(path),
                })
            }
            _ => Err(bad("expected s3://BUCKET/PREFIX or file:///PATH")),
        }
    }
}

impl std::fmt::Display for ArchiveUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ArchiveUrl::S3 { bucket, prefix } if prefix.is_empty() => write!(f, "s3://{bucket}"),
            ArchiveUrl::S3 { bucket, prefix } => write!(f, "s3://{bucket}/{prefix}"),
            ArchiveUrl::File { root } => write!(f, "file://{}", root.display()),
        }
    }
}

/// A file's length and SHA-256 (lower-case hex).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Digest256 {
    /// Bytes.
    pub size: u64,
    /// SHA-256, 64 hex digits.
    pub sha256: String,
}

/// A local file's size and SHA-256.
pub fn digest_file(path: &Path) -> Result<Digest256, ArchiveError> {
    use std::io::Read;
    let io = |source| ArchiveError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let mut hash = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut size = 0u64;
    loop {
        match f.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                hash.update(&buf[..n]);
                size += n as u64;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(io(e)),
        }
    }
    Ok(Digest256 {
        size,
        sha256: hex(&hash.finalize()),
    })
}

/// An open archive.
#[derive(Debug, Clone)]
pub struct Archive {
    store: Arc<dyn ObjectStore>,
    prefix: ObjectPath,
    url: ArchiveUrl,
}

impl Archive {
    /// A client for `url`. S3: the bucket and endpoint from the URL and the `AWS_*`
    /// variables (`AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`, `AWS_REGION`,
    /// `AWS_ENDPOINT_URL`, `AWS_ALLOW_HTTP`, …), each request limited to
    /// [`REQUEST_TIMEOUT`] and retried twice. File: the directory, created when missing.
    pub fn open(url: &ArchiveUrl) -> Result<Archive, ArchiveError> {
        let at = url.to_string();
        let store_err = |source| ArchiveError::Store {
            at: at.clone(),
            source,
        };
        let (store, prefix): (Arc<dyn ObjectStore>, &str) = match url {
            ArchiveUrl::S3 { bucket, prefix } => {
                use object_store::aws::{AmazonS3Builder, AmazonS3ConfigKey};
                use object_store::ClientConfigKey;
                let s3 = AmazonS3Builder::from_env()
                    .with_bucket_name(bucket)
                    .with_config(
                        AmazonS3ConfigKey::Client(ClientConfigKey::Timeout),
                        REQUEST_TIMEOUT,
                    )
                    .with_config(
                        AmazonS3ConfigKey::Client(ClientConfigKey::ConnectTimeout),
                        "10s",
                    )
                    .with_retry(object_store::RetryConfig {
                        max_retries: 2,
                        retry_timeout: Duration::from_secs(60),
                        ..Default::default()
                    })
                    .build()
                    .map_err(store_err)?;
                (Arc::new(s3), prefix.as_str())
            }
            ArchiveUrl::File { root } => {
                crate::datadir::create_shared_dir(root).map_err(|source| ArchiveError::Io {
                    path: root.display().to_string(),
                    source,
                })?;
                let fs = object_store::local::LocalFileSystem::new_with_prefix(root)
                    .map_err(store_err)?;
                (Arc::new(fs), "")
            }
        };
        Ok(Archive {
            store,
            prefix: ObjectPath::from(prefix),
            url: url.clone(),
        })
    }

    /// The archive's URL.
    pub fn url(&self) -> &ArchiveUrl {
        &self.url
    }

    /// The object of `name` under `PREFIX/<station>/`.
    pub fn key(&self, station: &str, name: &str) -> ObjectPath {
        self.prefix.child(station).child(name)
    }

    /// An object's address for people and logs, as `stagecal info` takes it back: its
    /// parts as they are, not percent-encoded.
    pub fn shown(&self, key: &ObjectPath) -> String {
        let raw: Vec<String> = key
            .parts()
            .map(|p| crate::store::station::percent_decoded(p.as_ref()))
            .collect();
        let raw = raw.join("/");
        match &self.url {
            ArchiveUrl::S3 { bucket, .. } => format!("s3://{bucket}/{raw}"),
            ArchiveUrl::File { root } => format!("file://{}/{raw}", root.display()),
        }
    }

    /// The object's size and digest when the archive holds one at `key` (`None`: none).
    pub async fn existing(&self, key: &ObjectPath) -> Result<Option<u64>, ArchiveError> {
        match self.store.head(key).await {
            Ok(m) => Ok(Some(m.size)),
            Err(object_store::Error::NotFound { .. }) => Ok(None),
            Err(e) => Err(self.err(key)(e)),
        }
    }

    fn err(&self, key: &ObjectPath) -> impl Fn(object_store::Error) -> ArchiveError + '_ {
        let at = self.shown(key);
        move |source| ArchiveError::Store {
            at: at.clone(),
            source,
        }
    }

    /// Uploads the file at `local` to `key` in parts of [`PART`] bytes, then reads it
    /// back: the size and SHA-256 of what the archive returns must be those of the bytes
    /// sent, and the file must not have changed meanwhile. Returns them.
    pub async fn upload_file(
        &self,
        local: &Path,
        key: &ObjectPath,
    ) -> Result<Digest256, ArchiveError> {
        use std::io::Read;
        let io = |source| ArchiveError::Io {
            path: local.display().to_string(),
            source,
        };
        let before = crate::run::stored::FileStamp::read(local).map_err(io)?;
        let mut file = std::fs::File::open(local).map_err(io)?;
        let upload = self.store.put_multipart(key).await.map_err(self.err(key))?;
        let mut w = WriteMultipart::new_with_chunk_size(upload, PART);
        let mut hash = Sha256::new();
        let mut size = 0u64;
        let mut buf = vec![0u8; 1 << 20];
        let sent: Result<(), ArchiveError> = async {
            loop {
                let n = match file.read(&mut buf) {
                    Ok(0) => break,
                    Ok(n) => n,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                    Err(e) => return Err(io(e)),
                };
                hash.update(&buf[..n]);
                size += n as u64;
                w.wait_for_capacity(IN_FLIGHT)
                    .await
                    .map_err(self.err(key))?;
                w.write(&buf[..n]);
            }
            Ok(())
        }
        .await;
        if let Err(e) = sent {
            let _ = w.abort().await;
            return Err(e);
        }
        w.finish().await.map_err(self.err(key))?;
        if crate::run::stored::FileStamp::read(local).map_err(io)? != before {
            return Err(ArchiveError::Changed {
                path: local.display().to_string(),
            });
        }
        let sent = Digest256 {
            size,
            sha256: hex(&hash.finalize()),
        };
        self.verify(key, &sent).await?;
        Ok(sent)
    }

    /// Uploads `bytes` to `key` whole, and reads them back as [`Archive::upload_file`]
    /// does.
    pub async fn upload_bytes(
        &self,
        bytes: Vec<u8>,
        key: &ObjectPath,
    ) -> Result<Digest256, ArchiveError> {
        let sent = Digest256 {
            size: bytes.len() as u64,
            sha256: hex(&Sha256::digest(&bytes)),
        };
        self.store
            .put(key, bytes.into())
            .await
            .map_err(self.err(key))?;
        self.verify(key, &sent).await?;
        Ok(sent)
    }

    /// Each range of [`PART`] bytes of the object, in order, to `each`; its length.
    async fn ranges(
        &self,
        key: &ObjectPath,
        mut each: impl FnMut(&[u8]) -> Result<(), ArchiveError>,
    ) -> Result<u64, ArchiveError> {
        let size = self.size(key).await?;
        let mut at = 0u64;
        while at < size {
            let end = (at + PART as u64).min(size);
            let part = self
                .store
                .get_range(key, at..end)
                .await
                .map_err(self.err(key))?;
            each(&part)?;
            at = end;
        }
        Ok(size)
    }

    /// The object's size and SHA-256 as the archive returns it, read in ranges.
    pub async fn digest(&self, key: &ObjectPath) -> Result<Digest256, ArchiveError> {
        let mut hash = Sha256::new();
        let size = self
            .ranges(key, |part| {
                hash.update(part);
                Ok(())
            })
            .await?;
        Ok(Digest256 {
            size,
            sha256: hex(&hash.finalize()),
        })
    }

    /// Checks that the archive returns `expect` for `key`.
    pub async fn verify(&self, key: &ObjectPath, expect: &Digest256) -> Result<(), ArchiveError> {
        let got = self.digest(key).await?;
        if got.size != expect.size {
            return Err(ArchiveError::Mismatch {
                object: self.shown(key),
                why: format!("{} bytes sent, {} stored", expect.size, got.size),
            });
        }
        if got.sha256 != expect.sha256 {
            return Err(ArchiveError::Mismatch {
                object: self.shown(key),
                why: format!("SHA-256 {} sent, {} read back", expect.sha256, got.sha256),
            });
        }
        Ok(())
    }

    /// The object's length.
    pub async fn size(&self, key: &ObjectPath) -> Result<u64, ArchiveError> {
        Ok(self.store.head(key).await.map_err(self.err(key))?.size)
    }

    /// Copies the object to the new file `dest` in ranges; returns its length.
    pub async fn download(&self, key: &ObjectPath, dest: &Path) -> Result<u64, ArchiveError> {
        use std::io::Write;
        let io = |source| ArchiveError::Io {
            path: dest.display().to_string(),
            source,
        };
        let mut out = {
            use std::os::unix::fs::OpenOptionsExt;
            std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .mode(crate::datadir::FILE_MODE)
                .open(dest)
                .map_err(io)?
        };
        let size = self
            .ranges(key, |part| out.write_all(part).map_err(io))
            .await?;
        out.sync_all().map_err(io)?;
        Ok(size)
    }

    /// The `*.mcap` objects directly under `PREFIX/`, with their last modification
    /// (ns since the Unix epoch), sorted by key.
    pub async fn files_here(&self) -> Result<Vec<(ObjectPath, u64)>, ArchiveError> {
        let prefix = (!self.prefix.as_ref().is_empty()).then_some(&self.prefix);
        let listed = self
            .store
            .list_with_delimiter(prefix)
            .await
            .map_err(self.err(&self.prefix))?;
        let mut out: Vec<(ObjectPath, u64)> = listed
            .objects
            .into_iter()
            .filter(|m| m.location.filename().is_some_and(|n| n.ends_with(".mcap")))
            .map(|m| {
                let ns = m
                    .last_modified
                    .timestamp_nanos_opt()
                    .and_then(|n| u64::try_from(n).ok())
                    .unwrap_or(0);
                (m.location, ns)
            })
            .collect();
        out.sort();
        Ok(out)
    }

    /// Every object under `PREFIX/` whose name ends in `.mcap`, as `(station, name)`
    /// for those exactly one level below it, sorted.
    pub async fn recordings(&self) -> Result<Vec<(String, String)>, ArchiveError> {
        use futures_util::TryStreamExt;
        let prefix = (!self.prefix.as_ref().is_empty()).then_some(&self.prefix);
        let all: Vec<_> = self
            .store
            .list(prefix)
            .try_collect()
            .await
            .map_err(self.err(&self.prefix))?;
        let mut out: Vec<(String, String)> = all
            .into_iter()
            .filter_map(|m| {
                let parts: Vec<String> = m
                    .location
                    .prefix_match(&self.prefix)?
                    .map(|p| p.as_ref().to_string())
                    .collect();
                match parts.as_slice() {
                    [station, name] if name.ends_with(".mcap") => {
                        Some((station.clone(), name.clone()))
                    }
                    _ => None,
                }
            })
            .collect();
        out.sort();
        Ok(out)
    }
}

/// A current-thread runtime for the client, for callers that are not async.
pub fn runtime() -> Result<tokio::runtime::Runtime, ArchiveError> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(ArchiveError::Runtime)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn archive_urls_parse_to_a_bucket_and_prefix_or_a_directory() {
        let s3 = |b: &str, p: &str| ArchiveUrl::S3 {
            bucket: b.into(),
            prefix: p.into(),
        };
        for (url, want) in [
            ("s3://lab-archive", s3("lab-archive", "")),
            ("s3://lab-archive/", s3("lab-archive", "")),
            (
                "S3://lab.archive/site-2/stations/",
                s3("lab.archive", "site-2/stations"),
            ),
            (
                "file:///srv/archive/",
                ArchiveUrl::File {
                    root: "/srv/archive".into(),
                },
            ),
            (
                "file://localhost/srv/a",
                ArchiveUrl::File {
                    root: "/srv/a".into(),
                },
            ),
        ] {
            assert_eq!(ArchiveUrl::parse(url).unwrap(), want, "{url}");
        }
        assert_eq!(
            ArchiveUrl::parse("s3://lab-archive/x/y/")
                .unwrap()
                .to_string(),
            "s3://lab-archive/x/y"
        );
        for bad in [
            "lab-archive",
            "http://lab/x",
            "s3://",
            "s3://ab",
            "s3://Lab",
            "s3://-lab",
            "s3://lab_x",
            "s3://lab/a//b",
            "s3://lab/../b",
            "s3://lab/a?x=1",
            "file://relative/path",
            "file:///srv/../etc",
            "file:///srv/a\nb",
        ] {
            assert!(
                matches!(ArchiveUrl::parse(bad), Err(ArchiveError::BadUrl { .. })),
                "{bad} accepted"
            );
        }
    }

    #[test]
    fn a_bad_urls_password_is_not_shown_and_objects_are_named_as_given() {
        let e = ArchiveUrl::parse("s3://u:secret-pw@lab/p")
            .unwrap_err()
            .to_string();
        assert!(!e.contains("secret-pw"), "{e}");
        let a = Archive::open(&ArchiveUrl::File {
            root: tempfile::tempdir().unwrap().path().join("a"),
        })
        .unwrap();
        let shown = a.shown(&a.key("st 1", "ü b.mcap"));
        assert!(shown.ends_with("/st 1/ü b.mcap"), "{shown}");
    }

    #[test]
    fn keep_local_days_needs_an_archive_and_a_number_of_days() {
        let c = |url: Option<&str>, days| ArchiveConfig {
            url: url.map(String::from),
            keep_local_days: days,
        };
        assert_eq!(c(None, None).target().unwrap(), None);
        assert!(c(Some("s3://lab-a"), Some(0.0)).target().unwrap().is_some());
        assert_eq!(
            c(Some("s3://lab-a"), Some(1.5)).keep_local(),
            Some(Duration::from_secs(129_600))
        );
        assert_eq!(c(Some("s3://lab-a"), None).keep_local(), None);
        for days in [-1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                c(Some("s3://lab-a"), Some(days)).target(),
                Err(ArchiveError::KeepDays { .. })
            ));
        }
        assert!(matches!(
            c(None, Some(3.0)).target(),
            Err(ArchiveError::KeepWithoutArchive)
        ));
    }

    #[test]
    fn a_file_archive_keeps_what_was_sent_and_the_read_back_sees_a_change() {
        let dir = tempfile::tempdir().unwrap();
        let local = dir.path().join("rec.mcap");
        // Three parts and a bit: the upload and the read-back go in ranges.
        let bytes: Vec<u8> = (0..(PART * 3 + 12_345))
            .map(|i| (i * 7 % 251) as u8)
            .collect();
        std::fs::write(&local, &bytes).unwrap();
        let url = ArchiveUrl::File {
            root: dir.path().join("archive"),
        };
        let a = Archive::open(&url).unwrap();
        let rt = runtime().unwrap();
        let key = a.key("bench-1", "rec.mcap");
        let d = rt.block_on(a.upload_file(&local, &key)).unwrap();
        assert_eq!(d.size, bytes.len() as u64);
        assert_eq!(d.sha256, hex(&Sha256::digest(&bytes)));
        let stored = dir.path().join("archive/bench-1/rec.mcap");
        assert_eq!(std::fs::read(&stored).unwrap(), bytes);
        let back = dir.path().join("back.mcap");
        assert_eq!(rt.block_on(a.download(&key, &back)).unwrap(), d.size);
        assert_eq!(std::fs::read(&back).unwrap(), bytes);
        assert_eq!(
            rt.block_on(a.recordings()).unwrap(),
            [("bench-1".to_string(), "rec.mcap".to_string())]
        );
        // One byte changed in the archive: the check names both digests.
        let mut changed = bytes.clone();
        changed[PART + 1] ^= 1;
        std::fs::write(&stored, &changed).unwrap();
        match rt.block_on(a.verify(&key, &d)) {
            Err(ArchiveError::Mismatch { why, .. }) => assert!(why.contains("SHA-256"), "{why}"),
            other => panic!("{other:?}"),
        }
        std::fs::write(&stored, &bytes[..10]).unwrap();
        match rt.block_on(a.verify(&key, &d)) {
            Err(ArchiveError::Mismatch { why, .. }) => {
                assert!(why.contains("stored"), "{why}")
            }
            other => panic!("{other:?}"),
        }
    }
}
