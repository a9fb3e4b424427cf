//! `--format`'s values: a document's forms ([`Render::FORMATS`]) by their names and
//! aliases, each with its `--help` line, so that a form a document gains is accepted
//! by every command that writes it.

use crate::nightly::NightlyFile;
use crate::render::{Format, Render};
use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};

/// The parser of `--format` for documents of type `R`.
pub fn of<R: Render>() -> impl TypedValueParser<Value = Format> {
    named(
        R::FORMATS
            .iter()
            .map(|&f| (f.name(), f.aliases(), R::about(f))),
        Format::from_name,
        "an output format",
    )
}

/// The parser of `stagecal report --format`: the files of a night.
pub fn nightly_files() -> impl TypedValueParser<Value = NightlyFile> {
    named(
        NightlyFile::ALL
            .iter()
            .map(|&f| (f.name(), f.aliases(), f.about())),
        NightlyFile::from_name,
        "a file of the report",
    )
}

/// A parser of values given by name or alias, each `(name, aliases, --help line)`, read
/// back with `from_name`; any other value is refused as not `what`.
fn named<T: Clone + Send + Sync + 'static>(
    values: impl Iterator<Item = (&'static str, &'static [&'static str], &'static str)>,
    from_name: fn(&str) -> Option<T>,
    what: &'static str,
) -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(values.map(|(name, aliases, about)| {
        PossibleValue::new(name)
            .aliases(aliases.iter().copied())
            .help(with_aliases(about, aliases))
    }))
    .try_map(move |name| from_name(&name).ok_or_else(|| format!("{name:?} is not {what}")))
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
