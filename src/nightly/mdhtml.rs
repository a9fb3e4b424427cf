//! The Markdown of [`crate::report::markdown`] as HTML, so that the page shows the
//! paper's tables exactly as `report.md` and `replay --format markdown` do.
//!
//! The parsing is pulldown-cmark's (CommonMark with its tables extension); this module
//! owns only what the page adds to its HTML. Raw HTML in the Markdown (a recording
//! name, a warning, a note) is shown as text, escaped, never passed through; links and
//! images become their text. Headings are shifted down for the page's outline. Tables
//! get `<th scope="col">` headers, `<th scope="row">` first cells and `class="num"` on
//! right-aligned (`---:`) columns (no inline `style`, which the page's CSS replaces);
//! a paragraph starting with `**Table` directly above a table becomes its `<caption>`.

use pulldown_cmark::{html, Alignment, CowStr, Event, HeadingLevel, Options, Parser, Tag, TagEnd};

/// Escapes text for HTML (element content and quoted attribute values).
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// The events of `md`, made safe: raw HTML becomes text (escaped when rendered),
/// links and images become their text, a soft line break a space.
fn events(md: &str) -> Vec<Event<'_>> {
    Parser::new_ext(md, Options::ENABLE_TABLES)
        .filter_map(|e| match e {
            Event::Html(h) | Event::InlineHtml(h) => Some(Event::Text(h)),
            Event::SoftBreak => Some(Event::Text(CowStr::Borrowed(" "))),
            Event::Start(Tag::Link { .. } | Tag::Image { .. })
            | Event::End(TagEnd::Link | TagEnd::Image) => None,
            e => Some(e),
        })
        .collect()
}

/// Inline Markdown of one line (`**strong**`, `` `code` ``, `*emphasis*`), escaped.
/// The line is always a paragraph's text: a leading marker Markdown would read as a
/// block (`# `, `- `, `1. `, `> `, a fence, a rule) stays text.
pub fn inline(s: &str) -> String {
    let line = as_paragraph(s.trim());
    let inner: Vec<Event> = events(&line)
        .into_iter()
        .filter(|e| {
            !matches!(
                e,
                Event::Start(Tag::Paragraph) | Event::End(TagEnd::Paragraph)
            )
        })
        .collect();
    render(inner)
}

/// `line` with a backslash before a leading block marker, so that CommonMark reads it
/// as paragraph text.
fn as_paragraph(line: &str) -> String {
    let b = line.as_bytes();
    let spaced = |i: usize| b.get(i).is_none_or(|c| *c == b' ' || *c == b'\t');
    let hashes = b.iter().take_while(|c| **c == b'#').count();
    let digits = b.iter().take_while(|c| c.is_ascii_digit()).count();
    let rule = line.len() >= 3
        && line.bytes().filter(|c| *c != b' ').count() >= 3
        && ["-", "*", "_"]
            .iter()
            .any(|m| line.bytes().all(|c| c == m.as_bytes()[0] || c == b' '));
    let at = if (1..=6).contains(&hashes) && spaced(hashes)
        || matches!(b.first(), Some(b'-' | b'+' | b'*')) && spaced(1)
        || matches!(b.first(), Some(b'>' | b'=' | b'['))
        || line.starts_with("```")
        || line.starts_with("~~~")
        || rule
    {
        Some(0)
    } else if (1..=9).contains(&digits)
        && matches!(b.get(digits), Some(b'.' | b')'))
        && spaced(digits + 1)
    {
        Some(digits)
    } else {
        None
    };
    match at {
        Some(i) => format!("{}\\{}", &line[..i], &line[i..]),
        None => line.to_string(),
    }
}

/// HTML of `events` by pulldown-cmark's renderer.
fn render<'a>(events: impl IntoIterator<Item = Event<'a>>) -> String {
    let mut out = String::new();
    html::push_html(&mut out, events.into_iter());
    out
}

/// Converts Markdown to HTML, headings shifted down by `shift` levels (at most `h6`).
pub fn to_html(md: &str, shift: usize) -> String {
    let ev = events(md);
    let mut out = String::new();
    let mut plain: Vec<Event> = Vec::new();
    let mut i = 0;
    while i < ev.len() {
        match &ev[i] {
            Event::Start(Tag::Paragraph) => {
                // Paragraphs do not nest: the first end is this one's.
                let end = ev[i..]
                    .iter()
                    .position(|e| matches!(e, Event::End(TagEnd::Paragraph)))
                    .map_or(ev.len(), |n| i + n);
                let body = &ev[i + 1..end.min(ev.len())];
                if let Some(Event::Start(Tag::Table(align))) = ev.get(end + 1) {
                    if is_caption(body) {
                        out.push_str(&render(plain.drain(..)));
                        let caption = render(body.iter().cloned());
                        let done = table(&mut out, &ev[end + 2..], align, Some(caption));
                        i = end + 2 + done;
                        continue;
                    }
                }
                plain.extend(ev[i..(end + 1).min(ev.len())].iter().cloned());
                i = end + 1;
            }
            Event::Start(Tag::Table(align)) => {
                out.push_str(&render(plain.drain(..)));
                i += 1 + table(&mut out, &ev[i + 1..], align, None);
            }
            Event::Start(Tag::Heading {
                level,
                id,
                classes,
                attrs,
            }) => {
                plain.push(Event::Start(Tag::Heading {
                    level: shifted(*level, shift),
                    id: id.clone(),
                    classes: classes.clone(),
                    attrs: attrs.clone(),
                }));
                i += 1;
            }
            Event::End(TagEnd::Heading(level)) => {
                plain.push(Event::End(TagEnd::Heading(shifted(*level, shift))));
                i += 1;
            }
            e => {
                plain.push(e.clone());
                i += 1;
            }
        }
    }
    out.push_str(&render(plain));
    out
}

/// `level` moved down by `shift`, at most `h6`.
fn shifted(level: HeadingLevel, shift: usize) -> HeadingLevel {
    HeadingLevel::try_from((level as usize + shift).min(6)).unwrap_or(HeadingLevel::H6)
}

/// True for a paragraph that starts with `**Table` or `**Resolution run` (the title of
/// a resolution run's error tables, which are not one of the paper's).
fn is_caption(body: &[Event]) -> bool {
    matches!(
        body,
        [Event::Start(Tag::Strong), Event::Text(t), ..] if t.starts_with("Table") || t.starts_with("Resolution run")
    )
}

/// Writes a table from the events after its start up to its end; returns how many
/// events it used (its end included).
fn table(out: &mut String, ev: &[Event], align: &[Alignment], caption: Option<String>) -> usize {
    let class = |j: usize| {
        if matches!(align.get(j), Some(Alignment::Right | Alignment::Center)) {
            " class=\"num\""
        } else {
            ""
        }
    };
    out.push_str("<table>\n");
    if let Some(c) = caption {
        out.push_str(&format!("<caption>{c}</caption>\n"));
    }
    let (mut head, mut col, mut cell) = (false, 0, Vec::new());
    let mut used = ev.len();
    for (n, e) in ev.iter().enumerate() {
        match e {
            Event::Start(Tag::TableHead) => {
                (head, col) = (true, 0);
                out.push_str("<thead><tr>");
            }
            Event::End(TagEnd::TableHead) => {
                head = false;
                out.push_str("</tr></thead>\n<tbody>\n");
            }
            Event::Start(Tag::TableRow) => {
                col = 0;
                out.push_str("<tr>");
            }
            Event::End(TagEnd::TableRow) => out.push_str("</tr>\n"),
            Event::Start(Tag::TableCell) => cell.clear(),
            Event::End(TagEnd::TableCell) => {
                let html = render(cell.drain(..));
                let tag = if head {
                    format!("<th scope=\"col\"{}>{html}</th>", class(col))
                } else if col == 0 {
                    format!("<th scope=\"row\">{html}</th>")
                } else {
                    format!("<td{}>{html}</td>", class(col))
                };
                out.push_str(&tag);
                col += 1;
            }
            Event::End(TagEnd::Table) => {
                used = n + 1;
                break;
            }
            e => cell.push(e.clone()),
        }
    }
    out.push_str("</tbody>\n</table>\n");
    used
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_get_scoped_headers_and_a_caption() {
        let md = "**Table 1.** Measured <x>.\n\n| Axis | Mean (µm) |\n|---|---:|\n| x | 0.1 |\n";
        let h = to_html(md, 1);
        assert!(
            h.contains("<caption><strong>Table 1.</strong> Measured &lt;x&gt;.</caption>"),
            "{h}"
        );
        assert!(
            h.contains("<th scope=\"col\">Axis</th><th scope=\"col\" class=\"num\">Mean (µm)</th>"),
            "{h}"
        );
        assert!(
            h.contains("<tr><th scope=\"row\">x</th><td class=\"num\">0.1</td></tr>"),
            "{h}"
        );
    }

    #[test]
    fn headings_lists_and_inline_markup() {
        let h = to_html("## a `b` & c\n\nWarnings:\n\n- one\n- two <3\n", 1);
        assert_eq!(
            h,
            "<h3>a <code>b</code> &amp; c</h3>\n<p>Warnings:</p>\n<ul>\n<li>one</li>\n<li>two &lt;3</li>\n</ul>\n"
        );
        // An unpaired marker stays text.
        assert_eq!(inline("a ** b"), "a ** b");
        assert_eq!(to_html("###### deep", 3), "<h6>deep</h6>\n");
    }

    #[test]
    fn raw_html_in_names_and_notes_is_escaped_not_passed_through() {
        // A recording named like a script, in a heading, a table cell, a note on a
        // line of its own (an HTML block to CommonMark) and a list item.
        let md = "## <script>alert(1)</script>.mcap (axis x)\n\n\
                  | Run | n |\n|---|---:|\n| <script>x</script> | 1 |\n\n\
                  <script>alert(2)</script>\n\n- note <img src=x onerror=alert(3)>\n";
        let h = to_html(md, 1);
        assert!(!h.contains("<script") && !h.contains("<img"), "{h}");
        assert!(
            h.contains("<h3>&lt;script&gt;alert(1)&lt;/script&gt;.mcap (axis x)</h3>"),
            "{h}"
        );
        assert!(
            h.contains("<th scope=\"row\">&lt;script&gt;x&lt;/script&gt;</th>"),
            "{h}"
        );
        assert!(h.contains("&lt;script&gt;alert(2)&lt;/script&gt;"), "{h}");
        assert!(
            h.contains("<li>note &lt;img src=x onerror=alert(3)&gt;</li>"),
            "{h}"
        );
        assert_eq!(
            inline("<script>alert(1)</script>.mcap"),
            "&lt;script&gt;alert(1)&lt;/script&gt;.mcap"
        );
    }

    #[test]
    fn links_become_text_and_inline_lines_stay_paragraph_text() {
        let h = to_html("[x](javascript:alert(1)) and ![alt](http://e/i.png)\n", 0);
        assert_eq!(h, "<p>x and alt</p>\n");
        // Leading block markers of a one-line text stay text.
        assert_eq!(inline("# 3 run.mcap"), "# 3 run.mcap");
        assert_eq!(inline("- x"), "- x");
        assert_eq!(inline("1. x"), "1. x");
        assert_eq!(inline("> x"), "&gt; x");
        assert_eq!(inline("---"), "---");
        assert_eq!(inline("**a** `b`"), "<strong>a</strong> <code>b</code>");
    }
}
