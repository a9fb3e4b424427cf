//! Golden files: the report of the shipped recordings against
//! `tests/golden/nightly-report.{md,json}` with the volatile fields replaced
//! (`UPDATE_GOLDEN=1` rewrites them), and the second report from the store's cache.

use super::*;

fn volatile(v: &mut Value, path: &[&str]) {
    let mut cur = v;
    for (k, key) in path.iter().enumerate() {
        if k + 1 == path.len() {
            if cur.get(*key).is_some() {
                cur[*key] = Value::String("<volatile>".into());
            }
            return;
        }
        cur = &mut cur[*key];
    }
}

/// The JSON with its volatile fields replaced.
fn stable_json(mut v: Value) -> String {
    for p in [
        &["nightly", "generated_at"][..],
        &["nightly", "period", "start"],
        &["nightly", "period", "end"],
        &["nightly", "recordings_dir"],
        &["nightly", "data_dir"],
    ] {
        volatile(&mut v, p);
    }
    if let Some(recs) = v["nightly"]["recordings"].as_array_mut() {
        for r in recs {
            r["modified"] = Value::String("<volatile>".into());
        }
    }
    serde_json::to_string_pretty(&v).unwrap() + "\n"
}

/// The Markdown with its volatile line replaced.
fn stable_md(md: &str) -> String {
    md.lines()
        .map(|l| {
            if l.starts_with("Generated: ") {
                "Generated: <volatile>".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

fn golden(name: &str, got: &str) {
    let path = root().join("tests/golden").join(name);
    if std::env::var_os("UPDATE_GOLDEN").is_some_and(|v| v == "1") {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, got).unwrap();
        eprintln!("updated {}", path.display());
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; run `UPDATE_GOLDEN=1 cargo test --test pipeline reports::nightly::` to create it",
            path.display()
        )
    });
    if want != got {
        let (w, g): (Vec<_>, Vec<_>) = (want.lines().collect(), got.lines().collect());
        let first = w
            .iter()
            .zip(&g)
            .position(|(a, b)| a != b)
            .unwrap_or(w.len().min(g.len()));
        panic!(
            "{} differs from the output at line {}:\n  golden: {:?}\n  output: {:?}\n(UPDATE_GOLDEN=1 rewrites it if the change is intended)",
            path.display(),
            first + 1,
            w.get(first),
            g.get(first)
        );
    }
}

#[test]
fn golden_report_of_the_shipped_recordings_and_the_store_cache() {
    let fx = fixture(&SHIPPED);
    let t = Instant::now();
    let first = make(&fx);
    let t_first = t.elapsed();
    assert_eq!(
        (
            first.recordings,
            first.analyzed,
            first.from_store,
            first.failed
        ),
        (3, 3, 0, 0)
    );
    assert_eq!(
        first.files,
        [
            "index.html",
            "report.md",
            "report.json",
            "points.csv",
            "compensation.csv"
        ]
    );
    assert_eq!(first.problems, 0);
    // The compensation table: per axis the latest complete run (session ids tie on
    // their start time here, then order by name: paper-x after paper-resolution-x).
    let comp = read(&fx, "compensation.csv");
    assert!(
        comp.starts_with(stagecal::report::compensation::HEADER),
        "{comp}"
    );
    assert!(
        comp.contains("# axis x: recording") && comp.contains("paper-x.mcap"),
        "{comp}"
    );
    assert!(
        comp.contains("# axis y: recording") && comp.contains("paper-y.mcap"),
        "{comp}"
    );
    let rows = comp.lines().filter(|l| !l.starts_with('#')).count();
    assert_eq!(rows, 1 + 32 + 32, "{comp}");
    let md = read(&fx, "report.md");
    let js = json(&fx);
    golden("nightly-report.md", &stable_md(&md));
    golden("nightly-report.json", &stable_json(js.clone()));

    // The second report of the same files takes every run from the store, and says
    // the same.
    let t = Instant::now();
    let second = make(&fx);
    let t_second = t.elapsed();
    assert_eq!((second.analyzed, second.from_store), (0, 3));
    let mut js2 = json(&fx);
    for r in js2["nightly"]["recordings"].as_array_mut().unwrap() {
        assert_eq!(r["source"], "store");
        r["source"] = Value::String("analyzed".into());
    }
    js2["nightly"]["from_store"] = 0.into();
    js2["nightly"]["analyzed"] = 3.into();
    assert_eq!(stable_json(js2), stable_json(js));
    eprintln!(
        "nightly report of the 3 shipped recordings: {:.2} s analyzing ({:.2} s inside generate), {:.2} s from the store",
        t_first.as_secs_f64(),
        first.elapsed_s,
        t_second.as_secs_f64()
    );
    // A touched file is analyzed again.
    set_mtime(&fx.recordings.join("paper-y.mcap"), local(night(), 5, 0));
    let third = make(&fx);
    assert_eq!((third.analyzed, third.from_store), (1, 2));
}
