//! The Markdown of [`crate::report::markdown`] as HTML, so that the page shows the
//! paper's tables exactly as `report.md` and `replay --format markdown` do.
//!
//! Only the subset that renderer writes: ATX headings, paragraphs, pipe tables (the
//! first row the header, `---:` right-aligned), `- ` lists, `**strong**` and
//! `` `code` ``. Text is escaped first, so nothing in a recording name or a warning can
//! become markup. Tables get `<th scope="col">` headers and `<th scope="row">` first
//! cells; a paragraph starting with `**Table` directly above a table becomes its
//! `<caption>`.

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

/// Inline Markdown of one line: escaped, then `**…**` and `` `…` `` (unpaired markers
/// stay as they are).
pub fn inline(s: &str) -> String {
    let e = esc(s);
    let e = pairs(&e, "**", "<strong>", "</strong>");
    pairs(&e, "`", "<code>", "</code>")
}

/// Replaces each pair of `marker` with `open` … `close`.
fn pairs(s: &str, marker: &str, open: &str, close: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(a) = rest.find(marker) {
        let Some(b) = rest[a + marker.len()..].find(marker) else {
            break;
        };
        let inner = &rest[a + marker.len()..a + marker.len() + b];
        out.push_str(&rest[..a]);
        out.push_str(open);
        out.push_str(inner);
        out.push_str(close);
        rest = &rest[a + 2 * marker.len() + b..];
    }
    out.push_str(rest);
    out
}

/// The cells of a table row `| a | b |`.
fn cells(line: &str) -> Vec<&str> {
    let t = line.trim();
    let t = t.strip_prefix('|').unwrap_or(t);
    let t = t.strip_suffix('|').unwrap_or(t);
    t.split('|').map(str::trim).collect()
}

/// Converts Markdown to HTML, headings shifted down by `shift` levels (at most `h6`).
pub fn to_html(md: &str, shift: usize) -> String {
    let lines: Vec<&str> = md.lines().collect();
    let mut out = String::new();
    let mut caption: Option<String> = None;
    let mut i = 0;
    let flush_caption = |out: &mut String, caption: &mut Option<String>| {
        if let Some(c) = caption.take() {
            out.push_str(&format!("<p>{c}</p>\n"));
        }
    };
    while i < lines.len() {
        let line = lines[i];
        let t = line.trim();
        if t.is_empty() {
            i += 1;
            continue;
        }
        if t.starts_with('|') {
            let start = i;
            while i < lines.len() && lines[i].trim().starts_with('|') {
                i += 1;
            }
            table(&mut out, &lines[start..i], caption.take());
            continue;
        }
        flush_caption(&mut out, &mut caption);
        if let Some(level) = heading_level(t) {
            let n = (level + shift).min(6);
            let text = t[level..].trim();
            out.push_str(&format!("<h{n}>{}</h{n}>\n", inline(text)));
            i += 1;
            continue;
        }
        if t.starts_with("- ") {
            out.push_str("<ul>\n");
            while i < lines.len() {
                let l = lines[i].trim();
                if let Some(item) = l.strip_prefix("- ") {
                    out.push_str(&format!("<li>{}</li>\n", inline(item)));
                    i += 1;
                } else if l.is_empty()
                    && lines.get(i + 1).is_some_and(|n| n.trim().starts_with("- "))
                {
                    i += 1;
                } else {
                    break;
                }
            }
            out.push_str("</ul>\n");
            continue;
        }
        // A paragraph: lines up to a blank line, a table, a heading or a list.
        let mut para = Vec::new();
        while i < lines.len() {
            let l = lines[i].trim();
            if l.is_empty()
                || l.starts_with('|')
                || heading_level(l).is_some()
                || l.starts_with("- ")
            {
                break;
            }
            para.push(l);
            i += 1;
        }
        let text = inline(&para.join(" "));
        let next_is_table = lines[i..]
            .iter()
            .find(|l| !l.trim().is_empty())
            .is_some_and(|l| l.trim().starts_with('|'));
        if para.first().is_some_and(|p| p.starts_with("**Table")) && next_is_table {
            caption = Some(text);
        } else {
            out.push_str(&format!("<p>{text}</p>\n"));
        }
    }
    flush_caption(&mut out, &mut caption);
    out
}

/// The level of an ATX heading (`## x` is 2), `None` for other lines.
fn heading_level(t: &str) -> Option<usize> {
    let n = t.bytes().take_while(|&b| b == b'#').count();
    ((1..=6).contains(&n) && t[n..].starts_with(' ')).then_some(n)
}

/// A pipe table: header row, alignment row, body rows.
fn table(out: &mut String, rows: &[&str], caption: Option<String>) {
    let Some((head, rest)) = rows.split_first() else {
        return;
    };
    let (align, body): (Vec<bool>, &[&str]) = match rest.split_first() {
        Some((a, body)) if cells(a).iter().all(|c| c.contains('-')) => {
            (cells(a).iter().map(|c| c.ends_with(':')).collect(), body)
        }
        _ => (Vec::new(), rest),
    };
    let class = |j: usize| {
        if align.get(j).copied().unwrap_or(false) {
            " class=\"num\""
        } else {
            ""
        }
    };
    out.push_str("<table>\n");
    if let Some(c) = caption {
        out.push_str(&format!("<caption>{c}</caption>\n"));
    }
    out.push_str("<thead><tr>");
    for (j, c) in cells(head).iter().enumerate() {
        out.push_str(&format!("<th scope=\"col\"{}>{}</th>", class(j), inline(c)));
    }
    out.push_str("</tr></thead>\n<tbody>\n");
    for row in body {
        out.push_str("<tr>");
        for (j, c) in cells(row).iter().enumerate() {
            if j == 0 {
                out.push_str(&format!("<th scope=\"row\">{}</th>", inline(c)));
            } else {
                out.push_str(&format!("<td{}>{}</td>", class(j), inline(c)));
            }
        }
        out.push_str("</tr>\n");
    }
    out.push_str("</tbody>\n</table>\n");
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
}
