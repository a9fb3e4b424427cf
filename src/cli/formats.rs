//! `--format`'s values: a document's forms ([`Render::FORMATS`]) by their names and
//! aliases, each with its `--help` line, so that a form a document gains is accepted
//! by every command that writes it.

use crate::nightly::NightlyFile;
use crate::render::{Format, Render};
use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};

/// The parser of `--format` for documents of type `R`.
pub fn of<R: Render>() -> impl TypedValueParser<Value = Format> {
    PossibleValuesParser::new(R::FORMATS.iter().map(|&f| {
        PossibleValue::new(f.name())
            .aliases(f.aliases().iter().copied())
            .help(with_aliases(R::about(f), f.aliases()))
    }))
    .try_map(|name| {
        Format::from_name(&name).ok_or_else(|| format!("{name:?} is not an output format"))
    })
}

/// The parser of `stagecal report --format`: the files of a night.
pub fn nightly_files() -> impl TypedValueParser<Value = NightlyFile> {
    PossibleValuesParser::new(NightlyFile::ALL.iter().map(|&f| {
        PossibleValue::new(f.name())
            .aliases(f.aliases().iter().copied())
            .help(with_aliases(f.about(), f.aliases()))
    }))
    .try_map(|name| {
        NightlyFile::from_name(&name).ok_or_else(|| format!("{name:?} is not a file of the report"))
    })
}

/// A value's `--help` line with the other names it is accepted by (clap shows only the
/// first name).
fn with_aliases(about: &str, aliases: &[&str]) -> String {
    if aliases.is_empty() {
        return about.to_string();
    }
    let also = aliases.join("`, `");
    match about.strip_suffix('.') {
        Some(about) => format!("{about} (also `{also}`)."),
        None => format!("{about} (also `{also}`)"),
    }
}
