//! The commands' recording arguments as URLs: `file:///PATH` is the local file at
//! PATH; `s3://BUCKET/KEY` is copied, in ranges of [`super::PART`] bytes, to a
//! temporary directory that lives as long as the [`Fetched`] (memory stays flat in the
//! object's length; the temporary directory needs room for the objects), under its own
//! file name so that reports name the recording as the archive does.

use super::{Archive, ArchiveError, ArchiveUrl};
use object_store::path::Path as ObjectPath;
use std::path::PathBuf;

/// Whether `arg` is an archive URL rather than a path.
pub fn is_url(arg: &std::path::Path) -> bool {
    let s = arg.to_string_lossy();
    let lower: String = s.chars().take(7).collect::<String>().to_ascii_lowercase();
    lower.starts_with("s3://") || lower == "file://"
}

/// The local files of a command's arguments, and the temporary copies' directory.
#[derive(Debug)]
pub struct Fetched {
    /// One path per argument, in order.
    pub paths: Vec<PathBuf>,
    /// Each copy's URL, by its path.
    urls: Vec<(PathBuf, String)>,
    /// Holds the copies of `s3://` objects (removed on drop).
    _copies: Option<tempfile::TempDir>,
}

impl Fetched {
    /// How outputs name `path`: the URL it was copied from, else the path itself.
    pub fn shown(&self, path: &str) -> String {
        self.urls
            .iter()
            .find(|(p, _)| p.as_os_str() == path)
            .map_or_else(|| path.to_string(), |(_, u)| u.clone())
    }

    /// `text` with each copy's path replaced by its URL (an error naming the file).
    pub fn relabel(&self, text: &str) -> String {
        self.urls.iter().fold(text.to_string(), |t, (p, u)| {
            t.replace(&p.display().to_string(), u)
        })
    }
}

/// Resolves each argument: a path as it is, a `file://` URL as its path, an `s3://`
/// object copied to a temporary file. The first object that cannot be read is the
/// error (naming it).
pub fn inputs(args: &[PathBuf]) -> Result<Fetched, ArchiveError> {
    let mut paths = Vec::with_capacity(args.len());
    let mut urls = Vec::new();
    let mut copies: Option<tempfile::TempDir> = None;
    let mut rt = None;
    for (i, a) in args.iter().enumerate() {
        if !is_url(a) {
            paths.push(a.clone());
            continue;
        }
        let text = a.to_string_lossy();
        match ArchiveUrl::parse(&text)? {
            ArchiveUrl::File { root } => {
                urls.push((root.clone(), text.into_owned()));
                paths.push(root)
            }
            ArchiveUrl::S3 { bucket, prefix } => {
                let name = prefix.rsplit('/').next().unwrap_or("").to_string();
                if name.is_empty() {
                    return Err(ArchiveError::BadUrl {
                        url: text.into_owned(),
                        why: "names a bucket, not an object: s3://BUCKET/KEY",
                    });
                }
                let dir = match &copies {
                    Some(d) => d,
                    None => copies.insert(
                        tempfile::Builder::new()
                            .prefix("stagecal-fetch-")
                            .tempdir()
                            .map_err(|source| ArchiveError::Io {
                                path: std::env::temp_dir().display().to_string(),
                                source,
                            })?,
                    ),
                };
                let sub = dir.path().join(i.to_string());
                std::fs::create_dir(&sub).map_err(|source| ArchiveError::Io {
                    path: sub.display().to_string(),
                    source,
                })?;
                let dest = sub.join(&name);
                let archive = Archive::open(&ArchiveUrl::S3 {
                    bucket,
                    prefix: String::new(),
                })?;
                let rt = match &rt {
                    Some(r) => r,
                    None => rt.insert(super::runtime()?),
                };
                rt.block_on(archive.download(&ObjectPath::from(prefix.as_str()), &dest))?;
                urls.push((dest.clone(), text.into_owned()));
                paths.push(dest);
            }
        }
    }
    Ok(Fetched {
        paths,
        urls,
        _copies: copies,
    })
}

/// A recordings directory given as a URL: `file:///PATH` is PATH; `s3://BUCKET/PREFIX`
/// is a temporary directory holding a copy of each `*.mcap` object directly under
/// PREFIX whose last modification `wanted` accepts (ns since the Unix epoch), each
/// file's modification time set to its object's.
#[derive(Debug)]
pub struct FetchedDir {
    /// The directory to read.
    pub path: PathBuf,
    /// The objects copied.
    pub copied: usize,
    /// The URL the copies came from.
    url: Option<String>,
    _copies: Option<tempfile::TempDir>,
}

impl FetchedDir {
    /// `text` with the copies' directory named by the URL it was copied from.
    pub fn relabel(&self, text: &str) -> String {
        match (&self._copies, &self.url) {
            (Some(d), Some(u)) => text.replace(&d.path().display().to_string(), u),
            _ => text.to_string(),
        }
    }
}

/// Resolves a recordings directory argument (see [`FetchedDir`]); a path stays as it is.
pub fn directory(
    arg: &std::path::Path,
    wanted: &dyn Fn(u64) -> bool,
) -> Result<FetchedDir, ArchiveError> {
    if !is_url(arg) {
        return Ok(FetchedDir {
            path: arg.to_path_buf(),
            copied: 0,
            url: None,
            _copies: None,
        });
    }
    let text = arg.to_string_lossy();
    let (bucket, prefix) = match ArchiveUrl::parse(&text)? {
        ArchiveUrl::File { root } => {
            return Ok(FetchedDir {
                path: root,
                copied: 0,
                url: None,
                _copies: None,
            })
        }
        ArchiveUrl::S3 { bucket, prefix } => (bucket, prefix),
    };
    let archive = Archive::open(&ArchiveUrl::S3 { bucket, prefix })?;
    let rt = super::runtime()?;
    let dir = tempfile::Builder::new()
        .prefix("stagecal-fetch-")
        .tempdir()
        .map_err(|source| ArchiveError::Io {
            path: std::env::temp_dir().display().to_string(),
            source,
        })?;
    let mut copied = 0;
    for (key, modified_ns) in rt.block_on(archive.files_here())? {
        if !wanted(modified_ns) {
            continue;
        }
        let Some(name) = key.filename().map(str::to_string) else {
            continue;
        };
        let dest = dir.path().join(&name);
        rt.block_on(archive.download(&key, &dest))?;
        let at = std::time::UNIX_EPOCH + std::time::Duration::from_nanos(modified_ns);
        std::fs::File::options()
            .write(true)
            .open(&dest)
            .and_then(|f| f.set_modified(at))
            .map_err(|source| ArchiveError::Io {
                path: dest.display().to_string(),
                source,
            })?;
        copied += 1;
    }
    Ok(FetchedDir {
        path: dir.path().to_path_buf(),
        copied,
        url: Some(text.trim_end_matches('/').to_string()),
        _copies: Some(dir),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_are_told_from_paths() {
        for url in [
            "s3://b/k.mcap",
            "S3://b/k",
            "file:///x.mcap",
            "FILE:///x",
            "s3://",
            "file://",
        ] {
            assert!(is_url(std::path::Path::new(url)), "{url}");
        }
        for path in ["x.mcap", "./s3://x", "/file:/x", "s3:/x", "file:/x", ""] {
            assert!(!is_url(std::path::Path::new(path)), "{path}");
        }
    }

    #[test]
    fn a_file_url_is_its_path_and_a_bucket_alone_is_refused() {
        let f = inputs(&["a.mcap".into(), "file:///srv/r/b.mcap".into()]).unwrap();
        assert_eq!(
            f.paths,
            [PathBuf::from("a.mcap"), PathBuf::from("/srv/r/b.mcap")]
        );
        assert_eq!(f.shown("/srv/r/b.mcap"), "file:///srv/r/b.mcap");
        assert_eq!(f.shown("a.mcap"), "a.mcap");
        assert!(matches!(
            inputs(&["s3://lab-archive/".into()]),
            Err(ArchiveError::BadUrl { .. })
        ));
        assert!(matches!(
            inputs(&["file://relative".into()]),
            Err(ArchiveError::BadUrl { .. })
        ));
    }
}
