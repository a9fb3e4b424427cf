//! What `stagecal verify` checks of a certificate stagecal wrote, on its bytes: the
//! report embedded as `report.json` and the SHA-256s its document information states
//! ([`read_pdf`]), and where a report recomputed from the recordings first differs
//! from the one stated ([`first_difference`]). Reading files and replaying are the
//! shell's.

/// What a certificate states about what it rests on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stated {
    /// The embedded report JSON, as embedded.
    pub report_json: Vec<u8>,
    /// The embedded `certificate.json` ([`super::Facts`]), as embedded (empty for a
    /// report, which has none).
    pub facts_json: Vec<u8>,
    /// The report's SHA-256 the document information states.
    pub report_sha256: String,
    /// The recordings' SHA-256s it states, in order.
    pub recording_sha256: Vec<String>,
}

/// Why a file is not a certificate this code can read.
#[derive(Debug, thiserror::Error)]
#[error("not a stagecal certificate: {0}")]
pub struct NotACertificate(pub String);

fn find(hay: &[u8], needle: &[u8], from: usize) -> Option<usize> {
    hay.get(from..)?
        .windows(needle.len())
        .position(|w| w == needle)
        .map(|i| i + from)
}

/// A literal string `(…)` of the document information, by its key.
fn info_string(pdf: &[u8], key: &str) -> Result<String, NotACertificate> {
    let k = format!("/{key} (");
    let at = find(pdf, k.as_bytes(), 0)
        .ok_or_else(|| NotACertificate(format!("no /{key} in its document information")))?;
    let start = at + k.len();
    let end =
        find(pdf, b")", start).ok_or_else(|| NotACertificate(format!("/{key} is not closed")))?;
    let v = std::str::from_utf8(&pdf[start..end])
        .map_err(|_| NotACertificate(format!("/{key} is not text")))?;
    if !v.bytes().all(|b| b.is_ascii_hexdigit() || b == b' ') {
        return Err(NotACertificate(format!("/{key} is not hexadecimal digits")));
    }
    Ok(v.to_string())
}

/// The embedded files' streams, in the order they come.
fn embedded(pdf: &[u8]) -> Result<Vec<Vec<u8>>, NotACertificate> {
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(at) = find(pdf, b"/Type /EmbeddedFile", from) {
        let obj_end = find(pdf, b"stream", at)
            .ok_or_else(|| NotACertificate("its embedded file has no stream".into()))?;
        // The stream's dictionary: from its object's start to `stream`.
        let dict = pdf[..at]
            .windows(4)
            .rposition(|w| w == b" obj")
            .ok_or_else(|| NotACertificate("its embedded file is in no object".into()))?;
        let len_at = find(&pdf[..obj_end], b"/Length ", dict)
            .ok_or_else(|| NotACertificate("its embedded file states no /Length".into()))?;
        let digits: String = pdf[len_at + 8..]
            .iter()
            .take_while(|b| b.is_ascii_digit())
            .map(|&b| char::from(b))
            .collect();
        let len: usize = digits
            .parse()
            .map_err(|_| NotACertificate("its embedded file's /Length is not a number".into()))?;
        let mut start = obj_end + b"stream".len();
        if pdf.get(start) == Some(&b'\r') {
            start += 1;
        }
        if pdf.get(start) == Some(&b'\n') {
            start += 1;
        }
        let body = pdf
            .get(start..start.saturating_add(len))
            .ok_or_else(|| NotACertificate("its embedded file is cut short".into()))?;
        out.push(body.to_vec());
        from = start + len;
    }
    Ok(out)
}

/// The embedded report and facts and the stated hashes of a certificate's PDF bytes.
/// What is found here is only where to start: `stagecal verify` makes the PDF again
/// from them and compares every byte.
pub fn read_pdf(pdf: &[u8]) -> Result<Stated, NotACertificate> {
    if !pdf.starts_with(b"%PDF-") {
        return Err(NotACertificate("it does not start with %PDF-".into()));
    }
    let files = embedded(pdf)?;
    let of = |format: &str| {
        let tag = format!("\"format\": \"{format}\"");
        files
            .iter()
            .find(|f| f.starts_with(b"{") && f.windows(tag.len()).any(|w| w == tag.as_bytes()))
            .cloned()
    };
    let report_json = of(crate::report::REPORT_FORMAT)
        .ok_or_else(|| NotACertificate("it embeds no report.json".into()))?;
    let facts_json = of(super::FACTS_FORMAT)
        .ok_or_else(|| NotACertificate("it embeds no certificate.json".into()))?;
    let report_sha256 = info_string(pdf, "StagecalReportSHA256")?;
    let recording_sha256 = info_string(pdf, "StagecalRecordingSHA256")?
        .split(' ')
        .filter(|s| !s.is_empty())
        .map(str::to_string)
        .collect();
    Ok(Stated {
        report_json,
        facts_json,
        report_sha256,
        recording_sha256,
    })
}

/// The first place, as a JSON path (`runs[0].stats.ratio.slope`), where `now`
/// differs from `stated`, with both values; `None` when they are equal.
pub fn first_difference(
    stated: &serde_json::Value,
    now: &serde_json::Value,
) -> Option<(String, String, String)> {
    use serde_json::Value;
    fn walk(a: &Value, b: &Value, path: &str) -> Option<(String, String, String)> {
        // Each value from a little before where the two first differ, at most 80
        // characters: two long strings that differ late show the difference.
        let (sa, sb) = (a.to_string(), b.to_string());
        let common = sa
            .chars()
            .zip(sb.chars())
            .take_while(|(x, y)| x == y)
            .count();
        let skip = common.saturating_sub(20);
        let short = |s: &str| {
            let tail: String = s.chars().skip(skip).collect();
            let lead = if skip > 0 { "…" } else { "" };
            if tail.chars().count() > 80 {
                format!("{lead}{}…", tail.chars().take(80).collect::<String>())
            } else {
                format!("{lead}{tail}")
            }
        };
        match (a, b) {
            (Value::Object(x), Value::Object(y)) => {
                let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
                keys.sort();
                keys.dedup();
                keys.into_iter().find_map(|k| {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    match (x.get(k), y.get(k)) {
                        (Some(u), Some(v)) => walk(u, v, &p),
                        (Some(u), None) => Some((p, u.to_string(), "absent".into())),
                        (None, Some(v)) => Some((p, "absent".into(), v.to_string())),
                        (None, None) => None,
                    }
                })
            }
            (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
                .iter()
                .zip(y)
                .enumerate()
                .find_map(|(i, (u, v))| walk(u, v, &format!("{path}[{i}]"))),
            (Value::Array(x), Value::Array(y)) => Some((
                path.to_string(),
                format!("{} items", x.len()),
                format!("{} items", y.len()),
            )),
            _ if a == b => None,
            _ => Some((
                if path.is_empty() {
                    "the report".into()
                } else {
                    path.to_string()
                },
                short(&sa),
                short(&sb),
            )),
        }
    }
    walk(stated, now, "")
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_first_difference_is_named_by_its_path() {
        let a = json!({"runs": [{"stats": {"ratio": 0.31277, "n": 3}}], "w": 1});
        let mut b = a.clone();
        assert_eq!(first_difference(&a, &b), None);
        b["runs"][0]["stats"]["ratio"] = json!(0.31278);
        assert_eq!(
            first_difference(&a, &b),
            Some((
                "runs[0].stats.ratio".into(),
                "0.31277".into(),
                "0.31278".into()
            ))
        );
        let mut c = a.clone();
        c["runs"][0]["stats"].as_object_mut().unwrap().remove("n");
        assert_eq!(
            first_difference(&a, &c).unwrap(),
            ("runs[0].stats.n".into(), "3".into(), "absent".into())
        );
        let d = json!({"runs": [], "w": 1});
        assert_eq!(
            first_difference(&a, &d).unwrap(),
            ("runs".into(), "1 items".into(), "0 items".into())
        );
        // Two long strings that differ late: each shown from just before.
        let long = |tail: &str| json!({"s": format!("{}{tail}", "x".repeat(200))});
        let (_, x, y) = first_difference(&long("AB"), &long("AC")).unwrap();
        assert!(x.starts_with('…') && x.ends_with("AB\""), "{x}");
        assert!(y.ends_with("AC\""), "{y}");
    }

    #[test]
    fn a_file_that_is_not_a_certificate_says_why() {
        assert!(read_pdf(b"{}").unwrap_err().to_string().contains("%PDF-"));
        let e = read_pdf(b"%PDF-1.7\n nothing").unwrap_err().to_string();
        assert!(e.contains("embeds no report.json"), "{e}");
        let report_only = b"%PDF-1.7\n6 0 obj\n<<\n  /Length 34\n  /Type /EmbeddedFile\n>>\nstream\n{\"format\": \"stagecal-report/1\"}\nendstream";
        let e = read_pdf(report_only).unwrap_err().to_string();
        assert!(e.contains("embeds no certificate.json"), "{e}");
        let cut = b"%PDF-1.7\n6 0 obj\n<<\n  /Length 99\n  /Type /EmbeddedFile\n>>\nstream\n{}";
        assert!(read_pdf(cut).unwrap_err().to_string().contains("cut short"));
        let both = b"%PDF-1.7\n6 0 obj\n<<\n  /Length 34\n  /Type /EmbeddedFile\n>>\nstream\n{\"format\": \"stagecal-report/1\"}\nendstream\n8 0 obj\n<<\n  /Length 39\n  /Type /EmbeddedFile\n>>\nstream\n{\"format\": \"stagecal-certificate/1\"}\nendstream";
        let e = read_pdf(both).unwrap_err().to_string();
        assert!(e.contains("StagecalReportSHA256"), "{e}");
    }
}
