//! A report's forms: text (the paper's layout), Markdown, report v1 JSON, and CSV (the
//! points, then the tables and the ISO 230-2 figures as parts).

use super::Report;
use crate::render::{self, Document, Format, Options, Part, Render, RenderError};

impl Render for Report {
    const FORMATS: &'static [Format] = &[Format::Text, Format::Markdown, Format::Json, Format::Csv];

    fn parts(format: Format) -> &'static [Part] {
        match format {
            Format::Csv => &[Part::Tables, Part::Iso230],
            Format::Text | Format::Markdown | Format::Json | Format::Html => &[],
        }
    }

    fn about(format: Format) -> &'static str {
        match format {
            Format::Text => "The paper's layout as text.",
            Format::Markdown => "Markdown tables.",
            Format::Json => "Report JSON v1.",
            Format::Csv => "CSV: the points, then the tables.",
            Format::Html => format.about(),
        }
    }

    fn render(&self, format: Format, options: &Options) -> Result<Document, RenderError> {
        Ok(match format {
            Format::Text => Document::one(super::text::render_with(self, options.detail)),
            Format::Markdown => Document::one(super::markdown::render(self)),
            Format::Json => Document::one(render::json(self)?),
            Format::Csv => {
                let mut parts = vec![(Part::Tables, super::csv::tables(self))];
                // A run without ISO 230-2 figures has no such file, rather than an empty one.
                if let Some(iso) = super::csv::iso230(self) {
                    parts.push((Part::Iso230, iso));
                }
                Document {
                    main: super::csv::points(self),
                    parts,
                }
            }
            Format::Html => return Err(RenderError::NoSuchForm(format)),
        })
    }
}
