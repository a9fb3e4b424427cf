//! The one list of output formats and the one seam every output goes through.
//!
//! Every document stagecal writes (a replay's [`crate::report::Report`], a recording's
//! `info`, the stage model, a hinge, the nightly report) implements [`Render`]: it says
//! which [`Format`]s it has and renders itself into a [`Document`]. The shells (`cli`,
//! `nightly`, `daemon`) pick a format by name through [`Format::from_name`] and write
//! whatever the document gives; none of them knows how a format is made.
//!
//! A new format is one variant here; every `match` on [`Format`] in the documents' impls
//! then fails to compile until it says what the new format is for that document (or
//! that the document has no such form), and `--format`'s accepted values follow each
//! document's [`Render::FORMATS`].

use std::fmt;

/// An output format, by what a reader does with it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Format {
    /// Text laid out for people (a terminal, a log).
    Text,
    /// Markdown: text with tables, for a wiki or a pull request.
    Markdown,
    /// JSON: the document's schema, for programs.
    Json,
    /// CSV: the document's rows, for a spreadsheet.
    Csv,
    /// HTML: a page for a browser (and its print view).
    Html,
}

impl Format {
    /// Every format.
    pub const ALL: [Format; 5] = [
        Format::Text,
        Format::Markdown,
        Format::Json,
        Format::Csv,
        Format::Html,
    ];

    /// Its name on a command line (`--format NAME`).
    pub fn name(self) -> &'static str {
        match self {
            Format::Text => "text",
            Format::Markdown => "markdown",
            Format::Json => "json",
            Format::Csv => "csv",
            Format::Html => "html",
        }
    }

    /// Other names accepted for it: `md` is what the file is called, so a user who
    /// knows `report.md` may type it.
    pub fn aliases(self) -> &'static [&'static str] {
        match self {
            Format::Markdown => &["md"],
            Format::Text | Format::Json | Format::Csv | Format::Html => &[],
        }
    }

    /// The format named `name` or one of its aliases (case as written).
    pub fn from_name(name: &str) -> Option<Format> {
        Format::ALL
            .into_iter()
            .find(|f| f.name() == name || f.aliases().contains(&name))
    }

    /// What it is, for `--help` (a document says more in [`Render::about`]).
    pub fn about(self) -> &'static str {
        match self {
            Format::Text => "Human-readable text.",
            Format::Markdown => "Markdown.",
            Format::Json => "JSON.",
            Format::Csv => "CSV.",
            Format::Html => "An HTML page.",
        }
    }

    /// Its media type, as an HTTP response names it.
    pub fn content_type(self) -> &'static str {
        match self {
            Format::Text => "text/plain; charset=utf-8",
            Format::Markdown => "text/markdown; charset=utf-8",
            Format::Json => "application/json",
            Format::Csv => "text/csv; charset=utf-8",
            Format::Html => "text/html; charset=utf-8",
        }
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A further file of a document that does not fit in one (CSV: one table per file).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// The tables (Tables 1–3, the strokes, the workspace).
    Tables,
    /// The ISO 230-2 figures, when a run has them.
    Iso230,
}

impl Part {
    /// What goes before the extension of the main file's name for this part
    /// (`points.csv` → `points-tables.csv`).
    pub fn suffix(self) -> &'static str {
        match self {
            Part::Tables => "-tables",
            Part::Iso230 => "-iso230",
        }
    }

    /// What the part holds, for a message naming the file.
    pub fn what(self) -> &'static str {
        match self {
            Part::Tables => "its tables",
            Part::Iso230 => "its ISO 230-2 figures",
        }
    }
}

/// A rendered document: its main text and the further parts it has in this format.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Document {
    /// The main text (standard output, or the file asked for).
    pub main: String,
    /// The further parts, in order (standard output after the main text, separated by
    /// a blank line, or a file each beside the main one).
    pub parts: Vec<(Part, String)>,
}

impl Document {
    /// A document of one text.
    pub fn one(main: String) -> Document {
        Document {
            main,
            parts: Vec::new(),
        }
    }

    /// The document as one text: the main one, then each part after a blank line (what
    /// a stream gets, where there is no file beside it for a part).
    pub fn whole(&self) -> String {
        let mut s = self.main.clone();
        for (_, part) in &self.parts {
            s.push('\n');
            s.push_str(part);
        }
        s
    }

    /// The text of `part`, when the document has it.
    pub fn part(&self, part: Part) -> Option<&str> {
        self.parts
            .iter()
            .find(|(p, _)| *p == part)
            .map(|(_, t)| t.as_str())
    }
}

/// How much of each uncertainty budget a text shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Detail {
    /// u_c, ν_eff, k and U of each budget.
    #[default]
    Summary,
    /// Every row of each budget too.
    Full,
}

/// What a renderer may be told beyond the format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Options {
    /// How much of each uncertainty budget the text shows.
    pub detail: Detail,
}

/// Why a document could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The document has no such form (a shell asked for a format not in
    /// [`Render::FORMATS`]).
    #[error("this output has no {0} form")]
    NoSuchForm(Format),
    /// The document could not be serialised as JSON.
    #[error("the output cannot be written as JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// A document with output formats.
pub trait Render {
    /// The formats it has, the first its default.
    const FORMATS: &'static [Format];

    /// The further parts a format of it has, in order (known before rendering, so a
    /// shell can check every file it will write before any work).
    fn parts(_format: Format) -> &'static [Part] {
        &[]
    }

    /// What `format` of it holds, for `--help`.
    fn about(format: Format) -> &'static str {
        format.about()
    }

    /// The document in `format`.
    fn render(&self, format: Format, options: &Options) -> Result<Document, RenderError>;
}

/// `value` as pretty-printed JSON with a final newline, the JSON form of every document.
pub fn json<T: serde::Serialize + ?Sized>(value: &T) -> Result<String, RenderError> {
    Ok(serde_json::to_string_pretty(value)? + "\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_and_alias_finds_its_format_and_no_other() {
        for f in Format::ALL {
            assert_eq!(Format::from_name(f.name()), Some(f));
            for a in f.aliases() {
                assert_eq!(Format::from_name(a), Some(f));
            }
            assert_eq!(f.to_string(), f.name());
        }
        let mut names: Vec<&str> = Format::ALL
            .iter()
            .flat_map(|f| std::iter::once(f.name()).chain(f.aliases().iter().copied()))
            .collect();
        let n = names.len();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), n, "a name is given to two formats");
        assert_eq!(Format::from_name("MD"), None);
        assert_eq!(Format::from_name(""), None);
        assert_eq!(Format::from_name("pdf"), None);
    }

    #[test]
    fn a_whole_document_is_its_main_text_then_each_part_after_a_blank_line() {
        let d = Document {
            main: "a\n".into(),
            parts: vec![(Part::Tables, "b\n".into()), (Part::Iso230, "c\n".into())],
        };
        assert_eq!(d.whole(), "a\n\nb\n\nc\n");
        assert_eq!(d.part(Part::Iso230), Some("c\n"));
        assert_eq!(Document::one("x".into()).whole(), "x");
        assert_eq!(Document::one("x".into()).part(Part::Tables), None);
    }

    #[test]
    fn json_ends_with_a_newline() {
        assert_eq!(json(&[1, 2]).unwrap(), "[\n  1,\n  2\n]\n");
    }
}
