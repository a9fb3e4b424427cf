//! A certificate's document laid out on A4 pages and written as PDF: text in the
//! standard Helvetica and Helvetica-Bold fonts (WinAnsiEncoding, nothing embedded but
//! the canonical report JSON the certificate rests on), every page headed with the
//! certificate's number, its banners and "page N of M".
//!
//! The bytes depend only on the document: no clock, no random id, so the same runs
//! and register give the same file.

use super::metrics::{HELVETICA, HELVETICA_BOLD};
use super::{Block, Document};
use pdf_writer::{Content, Name, Pdf, Rect, Ref, Str, TextStr};

/// A4, in points.
const PAGE_W: f32 = 595.276;
const PAGE_H: f32 = 841.89;
const LEFT: f32 = 56.0;
const RIGHT: f32 = PAGE_W - 56.0;
/// The first baseline below the page header.
const TOP: f32 = PAGE_H - 92.0;
const BOTTOM: f32 = 56.0;
/// Body text size, pt.
const BODY: f32 = 9.5;
/// The width of a field's label column, pt.
const LABEL_W: f32 = 150.0;

/// `c` in WinAnsiEncoding, when it has a code there.
fn winansi(c: char) -> Option<u8> {
    const HIGH: [(char, u8); 27] = [
        ('€', 0x80),
        ('‚', 0x82),
        ('ƒ', 0x83),
        ('„', 0x84),
        ('…', 0x85),
        ('†', 0x86),
        ('‡', 0x87),
        ('ˆ', 0x88),
        ('‰', 0x89),
        ('Š', 0x8A),
        ('‹', 0x8B),
        ('Œ', 0x8C),
        ('Ž', 0x8E),
        ('‘', 0x91),
        ('’', 0x92),
        ('“', 0x93),
        ('”', 0x94),
        ('•', 0x95),
        ('–', 0x96),
        ('—', 0x97),
        ('˜', 0x98),
        ('™', 0x99),
        ('š', 0x9A),
        ('›', 0x9B),
        ('œ', 0x9C),
        ('ž', 0x9E),
        ('Ÿ', 0x9F),
    ];
    match c as u32 {
        0x20..=0x7E | 0xA0..=0xFF => Some(c as u8),
        _ => HIGH.iter().find(|(h, _)| *h == c).map(|(_, b)| *b),
    }
}

/// Whether every character of `text` has a code in WinAnsiEncoding.
pub fn printable(text: &str) -> bool {
    text.chars().all(|c| winansi(c).is_some())
}

/// `text` as WinAnsi bytes: a character the encoding lacks is spelled in ASCII
/// (`ν` `nu`, `≤` `<=`), a control character is a space.
pub fn encode(text: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(text.len());
    for c in text.chars() {
        match winansi(c) {
            Some(b) => out.push(b),
            None if c.is_control() => out.push(b' '),
            None => out.extend(
                crate::outcome::spelled(&c.to_string(), crate::outcome::Charset::Ascii)
                    .bytes()
                    .filter(|b| (0x20..0x7F).contains(b)),
            ),
        }
    }
    out
}

/// The width of WinAnsi `bytes` at `size` pt.
fn width(bytes: &[u8], size: f32, bold: bool) -> f32 {
    let table = if bold { &HELVETICA_BOLD } else { &HELVETICA };
    let units: u32 = bytes
        .iter()
        .map(|&b| match b {
            32..=255 => u32::from(table[usize::from(b) - 32]),
            _ => 0,
        })
        .sum();
    units as f32 * size / 1000.0
}

/// `text` broken into lines of at most `max` pt: at spaces, and inside a word only
/// when the word alone is wider (a SHA-256, a long path).
fn wrap(text: &str, max: f32, size: f32, bold: bool) -> Vec<Vec<u8>> {
    let mut lines = Vec::new();
    for para in text.split('\n') {
        let mut line: Vec<u8> = Vec::new();
        for word in para.split(' ').filter(|w| !w.is_empty()) {
            let w = encode(word);
            let mut candidate = line.clone();
            if !candidate.is_empty() {
                candidate.push(b' ');
            }
            candidate.extend_from_slice(&w);
            if width(&candidate, size, bold) <= max {
                line = candidate;
                continue;
            }
            if !line.is_empty() {
                lines.push(std::mem::take(&mut line));
            }
            // The word alone: broken where it must be.
            for &b in &w {
                line.push(b);
                if width(&line, size, bold) > max && line.len() > 1 {
                    let last = line.pop().unwrap_or(b' ');
                    lines.push(std::mem::replace(&mut line, vec![last]));
                }
            }
        }
        lines.push(line);
    }
    lines
}

/// One line of text placed on a page.
struct Placed {
    x: f32,
    y: f32,
    size: f32,
    bold: bool,
    text: Vec<u8>,
}

/// A page's text and rules.
#[derive(Default)]
struct Page {
    text: Vec<Placed>,
    rules: Vec<(f32, f32, f32)>,
}

/// The layout in progress: the pages so far and the next baseline.
struct Layout {
    pages: Vec<Page>,
    y: f32,
}

impl Layout {
    fn new() -> Layout {
        Layout {
            pages: vec![Page::default()],
            y: TOP,
        }
    }

    /// Room for `height` pt below the current line, or a new page.
    fn room(&mut self, height: f32) {
        if self.y - height < BOTTOM {
            self.pages.push(Page::default());
            self.y = TOP;
        }
    }

    fn page(&mut self) -> &mut Page {
        let last = self.pages.len() - 1;
        &mut self.pages[last]
    }

    fn line(&mut self, x: f32, size: f32, bold: bool, text: Vec<u8>) {
        let y = self.y;
        self.page().text.push(Placed {
            x,
            y,
            size,
            bold,
            text,
        });
    }

    fn lines(&mut self, x: f32, max: f32, size: f32, bold: bool, text: &str) {
        for l in wrap(text, max, size, bold) {
            self.room(size * 1.35);
            self.line(x, size, bold, l);
            self.y -= size * 1.35;
        }
    }

    fn block(&mut self, block: &Block) {
        match block {
            Block::Title(t) => {
                self.room(30.0);
                self.lines(LEFT, RIGHT - LEFT, 16.0, true, t);
                self.y -= 4.0;
            }
            Block::Heading(t) => {
                // A heading is not left alone at the foot of a page.
                self.room(90.0);
                self.y -= 6.0;
                self.lines(LEFT, RIGHT - LEFT, 11.0, true, t);
                let y = self.y + 8.0;
                self.page().rules.push((LEFT, RIGHT, y));
                self.y -= 2.0;
            }
            Block::Para(t) => {
                // A short paragraph is not split across pages.
                let n = wrap(t, RIGHT - LEFT, BODY, false).len() as f32;
                if n <= 6.0 {
                    self.room(n * BODY * 1.35);
                }
                self.lines(LEFT, RIGHT - LEFT, BODY, false, t);
                self.y -= 3.0;
            }
            Block::Field(label, value) => {
                let labels = wrap(label, LABEL_W - 8.0, BODY, true);
                let values = wrap(value, RIGHT - LEFT - LABEL_W, BODY, false);
                let n = labels.len().max(values.len());
                for i in 0..n {
                    self.room(BODY * 1.35);
                    if let Some(l) = labels.get(i) {
                        self.line(LEFT, BODY, true, l.clone());
                    }
                    if let Some(v) = values.get(i) {
                        self.line(LEFT + LABEL_W, BODY, false, v.clone());
                    }
                    self.y -= BODY * 1.35;
                }
                self.y -= 1.5;
            }
            Block::Table {
                widths,
                figures,
                header,
                rows,
            } => self.table(widths, figures, header, rows),
        }
    }

    /// A table on one page when it fits on one (else its header repeated on each
    /// page it runs over), figures right-aligned.
    fn table(&mut self, widths: &[f32], figures: &[bool], header: &[String], rows: &[Vec<String>]) {
        let size = BODY - 0.5;
        let step = size * 1.4;
        let head = |l: &mut Layout| {
            l.row(widths, figures, header, size, true);
            let y = l.y + step - 3.0;
            l.page()
                .rules
                .push((LEFT, LEFT + widths.iter().sum::<f32>(), y));
        };
        let whole = step * (rows.len() as f32 + 1.0);
        self.room(whole.min(TOP - BOTTOM));
        head(self);
        for r in rows {
            if self.y - step < BOTTOM {
                self.room(f32::MAX);
                head(self);
            }
            self.row(widths, figures, r, size, false);
        }
        self.y -= 4.0;
    }

    /// One row: each cell wrapped to its column (6 pt apart), the row as tall as its
    /// tallest cell.
    fn row(&mut self, widths: &[f32], figures: &[bool], cells: &[String], size: f32, bold: bool) {
        let wrapped: Vec<Vec<Vec<u8>>> = widths
            .iter()
            .zip(cells)
            .map(|(w, c)| wrap(c, w - 6.0, size, bold))
            .collect();
        let height = wrapped.iter().map(Vec::len).max().unwrap_or(1);
        for k in 0..height {
            let mut x = LEFT;
            for (i, (w, lines)) in widths.iter().zip(&wrapped).enumerate() {
                if let Some(text) = lines.get(k) {
                    let at = if figures.get(i).copied().unwrap_or(false) {
                        x + w - width(text, size, bold)
                    } else {
                        x
                    };
                    self.line(at, size, bold, text.clone());
                }
                x += w;
            }
            self.y -= size * 1.4;
        }
    }
}

/// The document as PDF bytes, and how many pages it has.
pub fn render(doc: &Document) -> (Vec<u8>, usize) {
    let mut layout = Layout::new();
    for b in &doc.blocks {
        layout.block(b);
    }
    let pages = layout.pages;
    let total = pages.len();
    let mut pdf = Pdf::new();
    let catalog = Ref::new(1);
    let tree = Ref::new(2);
    let regular = Ref::new(3);
    let bold = Ref::new(4);
    let info = Ref::new(5);
    let report_file = Ref::new(6);
    let report_spec = Ref::new(7);
    let facts_file = Ref::new(8);
    let facts_spec = Ref::new(9);
    let first_page = 10;
    let page_ids: Vec<Ref> = (0..total)
        .map(|i| Ref::new(first_page + 2 * i as i32))
        .collect();
    {
        let mut c = pdf.catalog(catalog);
        c.pages(tree);
        // A name tree's keys in order.
        c.names()
            .embedded_files()
            .names()
            .insert(Str(b"certificate.json"), facts_spec)
            .insert(Str(b"report.json"), report_spec);
    }
    pdf.pages(tree)
        .kids(page_ids.iter().copied())
        .count(total as i32);
    for (id, name) in [(regular, "Helvetica"), (bold, "Helvetica-Bold")] {
        pdf.type1_font(id)
            .base_font(Name(name.as_bytes()))
            .encoding_predefined(Name(b"WinAnsiEncoding"));
    }
    for (file, spec, name, bytes, what) in [
        (
            report_file,
            report_spec,
            "report.json",
            &doc.report_json,
            "The canonical report JSON this certificate rests on",
        ),
        (
            facts_file,
            facts_spec,
            "certificate.json",
            &doc.facts_json,
            "What the certificate was made from besides its report and the asset register",
        ),
    ] {
        pdf.embedded_file(file, bytes)
            .subtype(Name(b"application/json"));
        pdf.file_spec(spec)
            .path(Str(name.as_bytes()))
            .unic_file(TextStr(name))
            .description(TextStr(what))
            .embedded_file(file);
    }
    {
        let mut i = pdf.document_info(info);
        i.title(TextStr(&format!("Calibration certificate {}", doc.number)));
        i.producer(TextStr(&doc.producer));
        i.subject(TextStr(&doc.subject));
        i.keywords(TextStr(&doc.keywords));
        i.pair(Name(b"StagecalReportSHA256"), TextStr(&doc.report_sha256));
        i.pair(
            Name(b"StagecalRecordingSHA256"),
            TextStr(&doc.recording_sha256.join(" ")),
        );
    }
    pdf.set_file_id((doc.file_id.to_vec(), doc.file_id.to_vec()));
    for (n, page) in pages.iter().enumerate() {
        let page_id = page_ids[n];
        let content_id = Ref::new(page_id.get() + 1);
        {
            let mut p = pdf.page(page_id);
            p.media_box(Rect::new(0.0, 0.0, PAGE_W, PAGE_H));
            p.parent(tree);
            p.contents(content_id);
            let mut resources = p.resources();
            let mut fonts = resources.fonts();
            fonts.pair(Name(b"F1"), regular);
            fonts.pair(Name(b"F2"), bold);
        }
        let mut c = Content::new();
        let header = encode(&format!("Calibration certificate No. {}", doc.number));
        let of = encode(&format!("page {} of {}", n + 1, total));
        let mut head = vec![
            Placed {
                x: LEFT,
                y: PAGE_H - 42.0,
                size: 9.0,
                bold: true,
                text: header,
            },
            Placed {
                x: RIGHT - width(&of, 9.0, false),
                y: PAGE_H - 42.0,
                size: 9.0,
                bold: false,
                text: of,
            },
        ];
        let mut y = PAGE_H - 55.0;
        for banner in &doc.banners {
            head.push(Placed {
                x: LEFT,
                y,
                size: 8.5,
                bold: true,
                text: encode(banner),
            });
            y -= 11.0;
        }
        c.set_line_width(0.5);
        c.move_to(LEFT, y + 4.0).line_to(RIGHT, y + 4.0).stroke();
        for (x1, x2, y) in &page.rules {
            c.move_to(*x1, *y).line_to(*x2, *y).stroke();
        }
        for t in head.iter().chain(&page.text) {
            c.begin_text();
            c.set_font(Name(if t.bold { b"F2" } else { b"F1" }), t.size);
            c.next_line(t.x, t.y);
            c.show(Str(&t.text));
            c.end_text();
        }
        pdf.stream(content_id, &c.finish());
    }
    (pdf.finish(), total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn widths_are_the_afm_figures() {
        // Helvetica: "H" 722, "i" 222, space 278; at 10 pt: 7.22 + 2.22.
        assert!((width(b"Hi", 10.0, false) - 9.44).abs() < 1e-4);
        assert!((width(b" ", 1000.0, false) - 278.0).abs() < 1e-3);
        // Helvetica-Bold "H" 722, "i" 278.
        assert!((width(b"Hi", 10.0, true) - 10.0).abs() < 1e-4);
        // µ (0xB5) 578 in groff's Helvetica, ± (0xB1) 584.
        assert!((width(&encode("µ±"), 1.0, false) - 1.162).abs() < 1e-6);
    }

    #[test]
    fn text_is_encoded_in_winansi_or_spelled() {
        assert_eq!(encode("0.5 µm ± 2 %"), b"0.5 \xb5m \xb1 2 %".to_vec());
        assert_eq!(encode("a – b"), b"a \x96 b".to_vec());
        assert_eq!(encode("ν ≤ 3"), b"nu <= 3".to_vec());
        assert_eq!(encode("a\u{7}b"), b"a b".to_vec());
    }

    #[test]
    fn a_sha256_is_never_broken_across_lines() {
        // The widest hex digits (556/1000 em each), after the widest label text.
        let hash = "e".repeat(64);
        let text = format!(
            "Recording 1 ({}, 123456789 bytes): SHA-256 {hash}",
            "W".repeat(40)
        );
        let lines = wrap(&text, RIGHT - LEFT, BODY, false);
        assert!(
            lines.iter().any(|l| l.ends_with(hash.as_bytes())),
            "{lines:?}"
        );
        assert!(width(hash.as_bytes(), BODY, false) < RIGHT - LEFT);
    }

    #[test]
    fn lines_break_at_spaces_and_inside_only_a_long_word() {
        let w = width(b"aaaa", 10.0, false);
        let lines = wrap("aa aa aa", w + 0.01, 10.0, false);
        assert_eq!(lines, vec![b"aa".to_vec(), b"aa".to_vec(), b"aa".to_vec()]);
        let lines = wrap("aaaaaaaaaa", w + 0.01, 10.0, false);
        assert_eq!(lines.concat(), b"aaaaaaaaaa".to_vec());
        assert!(lines.iter().all(|l| width(l, 10.0, false) <= w + 0.01));
        assert_eq!(wrap("", 100.0, 10.0, false), vec![Vec::<u8>::new()]);
        assert_eq!(wrap("a\nb", 100.0, 10.0, false).len(), 2);
    }
}
