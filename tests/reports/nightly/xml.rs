//! A strict XML well-formedness checker (no XML crate is available): tags nest,
//! attributes are quoted, `&` starts an entity, one root; and the SVGs of a page.

/// Checks that `doc` is one well-formed XML element (after an optional `<!DOCTYPE>`):
/// every start tag is closed in order, attribute values are quoted and unique, `<`
/// never appears in text or values, and `&` starts `&name;` (amp, lt, gt, quot, apos)
/// or a character reference. Returns the number of elements.
pub(crate) fn check_xml(doc: &str) -> Result<usize, String> {
    let b = doc.as_bytes();
    let mut i = 0;
    let mut stack: Vec<&str> = Vec::new();
    let mut elements = 0;
    let mut roots = 0;
    let line = |i: usize| doc[..i].matches('\n').count() + 1;
    let check_text = |s: &str, at: usize| -> Result<(), String> {
        let mut rest = s;
        while let Some(k) = rest.find('&') {
            let tail = &rest[k + 1..];
            let end = tail
                .find(';')
                .ok_or_else(|| format!("line {}: '&' without ';'", line(at)))?;
            let name = &tail[..end];
            let ok = matches!(name, "amp" | "lt" | "gt" | "quot" | "apos")
                || (name.starts_with("#x")
                    && name.len() > 2
                    && name[2..].bytes().all(|c| c.is_ascii_hexdigit()))
                || (name.starts_with('#')
                    && name.len() > 1
                    && name[1..].bytes().all(|c| c.is_ascii_digit()));
            if !ok {
                return Err(format!("line {}: bad entity &{name};", line(at)));
            }
            rest = &tail[end + 1..];
        }
        Ok(())
    };
    let is_name = |c: u8| c.is_ascii_alphanumeric() || matches!(c, b'-' | b'_' | b':' | b'.');
    while i < b.len() {
        if b[i] != b'<' {
            let next = doc[i..].find('<').map_or(b.len(), |k| i + k);
            let text = &doc[i..next];
            if stack.is_empty() && !text.trim().is_empty() {
                return Err(format!("line {}: text outside the root", line(i)));
            }
            check_text(text, i)?;
            i = next;
            continue;
        }
        let rest = &doc[i..];
        if rest.starts_with("<!--") {
            let end = rest
                .find("-->")
                .ok_or_else(|| format!("line {}: unclosed comment", line(i)))?;
            i += end + 3;
            continue;
        }
        if rest.starts_with("<!DOCTYPE") {
            if elements > 0 {
                return Err(format!("line {}: DOCTYPE after the root", line(i)));
            }
            let end = rest.find('>').ok_or("unclosed DOCTYPE")?;
            i += end + 1;
            continue;
        }
        if rest.starts_with("<?") {
            let end = rest.find("?>").ok_or("unclosed processing instruction")?;
            i += end + 2;
            continue;
        }
        if let Some(close) = rest.strip_prefix("</") {
            let end = close
                .find('>')
                .ok_or_else(|| format!("line {}: unclosed end tag", line(i)))?;
            let name = close[..end].trim_end();
            match stack.pop() {
                Some(open) if open == name => {}
                Some(open) => return Err(format!("line {}: </{name}> closes <{open}>", line(i))),
                None => return Err(format!("line {}: </{name}> without a start tag", line(i))),
            }
            i += 2 + end + 1;
            continue;
        }
        // A start tag.
        let mut j = i + 1;
        while j < b.len() && is_name(b[j]) {
            j += 1;
        }
        let name = &doc[i + 1..j];
        if name.is_empty() {
            return Err(format!("line {}: '<' not starting a tag", line(i)));
        }
        let mut attrs: Vec<&str> = Vec::new();
        let self_closing;
        loop {
            while j < b.len() && b[j].is_ascii_whitespace() {
                j += 1;
            }
            if j >= b.len() {
                return Err(format!("line {}: unclosed <{name}", line(i)));
            }
            if b[j] == b'>' {
                self_closing = false;
                j += 1;
                break;
            }
            if doc[j..].starts_with("/>") {
                self_closing = true;
                j += 2;
                break;
            }
            let a0 = j;
            while j < b.len() && is_name(b[j]) {
                j += 1;
            }
            let attr = &doc[a0..j];
            if attr.is_empty() {
                return Err(format!("line {}: junk in <{name}>", line(j)));
            }
            if attrs.contains(&attr) {
                return Err(format!(
                    "line {}: duplicate attribute {attr} in <{name}>",
                    line(j)
                ));
            }
            attrs.push(attr);
            if b.get(j) != Some(&b'=') {
                return Err(format!(
                    "line {}: attribute {attr} of <{name}> has no value",
                    line(j)
                ));
            }
            j += 1;
            let q = *b.get(j).ok_or("end in an attribute")?;
            if q != b'"' && q != b'\'' {
                return Err(format!(
                    "line {}: unquoted value of {attr} in <{name}>",
                    line(j)
                ));
            }
            let end = doc[j + 1..]
                .find(q as char)
                .ok_or_else(|| format!("line {}: unterminated value of {attr}", line(j)))?;
            let value = &doc[j + 1..j + 1 + end];
            if value.contains('<') {
                return Err(format!("line {}: '<' in the value of {attr}", line(j)));
            }
            check_text(value, j)?;
            j += 1 + end + 1;
        }
        if stack.is_empty() {
            roots += 1;
            if roots > 1 {
                return Err(format!("line {}: a second root <{name}>", line(i)));
            }
        }
        elements += 1;
        if !self_closing {
            stack.push(name);
        }
        i = j;
    }
    if let Some(open) = stack.last() {
        return Err(format!("<{open}> is never closed"));
    }
    if roots != 1 {
        return Err("no root element".into());
    }
    Ok(elements)
}

#[test]
fn the_xml_checker_catches_what_it_should() {
    assert!(check_xml("<a><b x=\"1\"/>t &amp; &#955; &#x3bb;</a>").is_ok());
    assert!(check_xml("<!DOCTYPE html>\n<html><meta charset=\"utf-8\"/></html>").is_ok());
    for bad in [
        "<a><b></a></b>",
        "<a>",
        "<a x=1></a>",
        "<a x=\"1\" x=\"2\"></a>",
        "<a>&nbsp;</a>",
        "<a>x & y</a>",
        "<a x=\"<\"></a>",
        "<a></a><b></b>",
        "<a>< b</a>",
        "</a>",
        "<a><meta charset=\"utf-8\"></a>",
    ] {
        assert!(check_xml(bad).is_err(), "{bad:?} passed");
    }
}

/// Every `<svg …>…</svg>` of a page.
pub(crate) fn svgs(page: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut rest = page;
    while let Some(a) = rest.find("<svg") {
        let Some(b) = rest[a..].find("</svg>") else {
            break;
        };
        out.push(&rest[a..a + b + "</svg>".len()]);
        rest = &rest[a + b + 6..];
    }
    out
}
