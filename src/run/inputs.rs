//! The two files a run's finishing reads, the stage description and the instrument
//! figures: read here, in the shell's floor, so that `stage` and `analysis` parse text
//! and touch no file. Every error names the file.

use crate::analysis::instruments::{self, Instruments, InstrumentsError};
use crate::assets::{self, Assets, AssetsError};
use crate::stage::description::{self, DescriptionError, Stage};
use std::path::{Path, PathBuf};

/// Reads, parses and validates a stage description file.
pub fn stage(path: &Path) -> Result<Stage, DescriptionError> {
    read(
        path,
        description::from_toml_str,
        |path, source| DescriptionError::Io { path, source },
        |path, source| DescriptionError::InFile { path, source },
    )
}

/// Reads, parses and validates an instruments file (over the embedded figures).
pub fn instruments(path: &Path) -> Result<Instruments, InstrumentsError> {
    read(
        path,
        instruments::from_toml_str,
        |path, source| InstrumentsError::Io { path, source },
        |path, source| InstrumentsError::InFile { path, source },
    )
}

/// Reads, parses and validates an asset register.
pub fn assets(path: &Path) -> Result<Assets, AssetsError> {
    read(
        path,
        assets::from_toml_str,
        |path, source| AssetsError::Io { path, source },
        |path, source| AssetsError::InFile { path, source },
    )
}

/// The text of the configuration file at `path` parsed: a file that cannot be read is
/// `io`'s error, one that does not parse `in_file`'s, each naming the file.
fn read<T, E>(
    path: &Path,
    parse: fn(&str) -> Result<T, E>,
    io: fn(PathBuf, std::io::Error) -> E,
    in_file: fn(PathBuf, Box<E>) -> E,
) -> Result<T, E> {
    let text = crate::datadir::inputs::read_config(path).map_err(|e| io(path.to_path_buf(), e))?;
    parse(&text).map_err(|e| in_file(path.to_path_buf(), Box::new(e)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_file_is_named_in_its_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("stagecal.toml");
        std::fs::write(&path, "[capture]\nband_um = 0.1\n").unwrap();
        let e = stage(&path).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with(&format!("stage description {}: ", path.display())),
            "{msg}"
        );
        assert!(matches!(
            e,
            DescriptionError::InFile { ref source, .. } if matches!(**source, DescriptionError::Parse(_))
        ));
    }

    #[test]
    fn missing_file_is_an_io_error() {
        let e = stage(Path::new("/nonexistent/stage.toml")).unwrap_err();
        assert!(matches!(e, DescriptionError::Io { .. }));
    }
    #[test]
    fn a_file_error_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("inst.toml");
        std::fs::write(&p, "[usb4432]\noffset_accuracy_v = -1.0\n").unwrap();
        let msg = instruments(&p).unwrap_err().to_string();
        assert!(msg.contains("inst.toml"), "{msg}");
        let msg = format!("{:#}", anyhow::Error::new(instruments(&p).unwrap_err()));
        assert!(msg.contains("usb4432.offset_accuracy_v"), "{msg}");
        assert!(instruments(&dir.path().join("none.toml")).is_err());
    }
}
