//! `stagecal certificate` end to end: twin recordings that name their instruments by
//! serial, the shipped asset register, the PDF read back with poppler's `pdftotext`,
//! `pdfinfo` and `pdfdetach` (Debian's poppler-utils, which `.ci/run` installs), and
//! every figure of the report it rests on found in the PDF's text in its printed form.
//! Then each refusal: a recording that names no sensor serial, a partial run, an
//! instrument past its due date (and the same allowed), a stage not in the register,
//! a bad number, a date of issue before the calibration, an existing output.

use sha2::Digest;
use stagecal::report::{tables, Report};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_stagecal");
const ASSETS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/assets.toml");

/// The issuer's flags of a signed certificate.
const SIGNED: [&str; 8] = [
    "--number",
    "EX-2026-0042",
    "--issued",
    "2026-12-14",
    "--authorised-by",
    "A. Metrologist",
    "--signer-role",
    "Head of laboratory",
];

fn run(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .env_remove("STAGECAL_LOG")
        .stdin(Stdio::null())
        .output()
        .expect("stagecal runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// poppler's tool `tool`, or None with the one line saying the test skipped (a
/// failure under `STAGECAL_REQUIRE_FLEET=1`, which `.ci/run` sets after installing
/// poppler-utils).
fn poppler(test: &str, tool: &str) -> Option<PathBuf> {
    let found = std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|p| p.join(tool))
            .find(|p| p.is_file())
    });
    if found.is_none() {
        let why = format!("{tool} (Debian's poppler-utils) is not installed");
        assert!(
            std::env::var_os("STAGECAL_REQUIRE_FLEET").is_none_or(|v| v != "1"),
            "{test}: STAGECAL_REQUIRE_FLEET=1 but {why}"
        );
        eprintln!("{test}: skipped: {why}");
    }
    found
}

/// Twin recordings of both axes that name their sensors by the register's serials,
/// made on 2026-12-13 (the register's certificates are due in June 2027).
pub(super) fn recordings(dir: &Path) -> [PathBuf; 2] {
    let config = dir.join("twin.toml");
    std::fs::write(
        &config,
        "[session.sensor_serials]\ninput = \"ECL202-EX-0001\"\nx = \"ECL202-EX-0002\"\ny = \"ECL202-EX-0003\"\nz = \"ECL202-EX-0004\"\n",
    )
    .unwrap();
    ["paper-x", "paper-y"].map(|preset| {
        let out = dir.join(format!("{preset}.mcap"));
        let o = run(
            dir,
            &[
                "simulate",
                "--preset",
                preset,
                "--seed",
                "7",
                "--sample-rate",
                "2048",
                "--start",
                "2026-12-13T01:00:00Z",
                "--config",
                config.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
        );
        assert!(o.status.success(), "simulate: {}", text(&o.stderr));
        out
    })
}

fn sha256_file(p: &Path) -> String {
    sha2::Sha256::digest(std::fs::read(p).unwrap())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The PDF's text, its pages split at form feeds, each page's whitespace collapsed.
fn pages(pdftotext: &Path, pdf: &Path) -> Vec<String> {
    let o = Command::new(pdftotext)
        .arg("-layout")
        .arg(pdf)
        .arg("-")
        .output()
        .unwrap();
    assert!(o.status.success(), "pdftotext: {}", text(&o.stderr));
    text(&o.stdout)
        .split('\u{c}')
        .filter(|p| !p.trim().is_empty())
        .map(|p| p.split_whitespace().collect::<Vec<_>>().join(" "))
        .collect()
}

pub(super) fn certificate(dir: &Path, files: &[PathBuf], extra: &[&str]) -> Output {
    let mut args = vec!["certificate"];
    args.extend(files.iter().map(|f| f.to_str().unwrap()));
    args.extend(["--assets", ASSETS]);
    args.extend(extra);
    run(dir, &args)
}

#[test]
fn a_certificate_states_the_reports_figures_and_the_hashes_it_rests_on() {
    let test = "a_certificate_states_the_reports_figures_and_the_hashes_it_rests_on";
    let (Some(pdftotext), Some(pdfinfo), Some(pdfdetach)) = (
        poppler(test, "pdftotext"),
        poppler(test, "pdfinfo"),
        poppler(test, "pdfdetach"),
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let files = recordings(dir.path());
    let pdf = dir.path().join("cert.pdf");
    let json = dir.path().join("report.json");
    let signed = |out: &Path, extra: &[&str]| {
        let mut a = vec!["--out", out.to_str().unwrap()];
        a.extend(SIGNED);
        a.extend(extra);
        certificate(dir.path(), &files, &a)
    };
    let o = signed(&pdf, &["--report-out", json.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let stdout = text(&o.stdout);
    assert!(
        stdout.contains("certificate EX-2026-0042 (authorised by A. Metrologist)"),
        "{stdout}"
    );

    // The report it rests on is replay's JSON with the same register, byte for byte.
    // (The certificate names its recordings by their file names: replay given just
    // those, in their directory, names them the same.)
    let mut replay = vec!["replay", "paper-x.mcap", "paper-y.mcap"];
    replay.extend(["--assets", ASSETS, "--format", "json"]);
    let r = run(dir.path(), &replay);
    assert_eq!(r.status.code(), Some(0), "{}", text(&r.stderr));
    let json_bytes = std::fs::read(&json).unwrap();
    assert_eq!(r.stdout, json_bytes, "--report-out is replay's JSON");
    let report: Report = serde_json::from_slice(&json_bytes).unwrap();
    for run in &report.runs {
        let source = &run.uncertainty.as_ref().unwrap().inputs.instruments;
        assert!(
            source.starts_with(
                "certificates EX-DAQ-2026-001 (SIM-4432-0001), EX-ECL-2026-011 (ECL202-EX-0001)"
            ),
            "{source}"
        );
    }

    let pages = pages(&pdftotext, &pdf);
    let n = pages.len();
    assert!(n >= 2, "{pages:?}");
    for (i, p) in pages.iter().enumerate() {
        assert!(
            p.contains("Calibration certificate No. EX-2026-0042"),
            "page {}: {p}",
            i + 1
        );
        assert!(
            p.contains(&format!("page {} of {n}", i + 1)),
            "page {}: {p}",
            i + 1
        );
        assert!(
            p.contains("SIMULATED"),
            "a twin run's page {} says so: {p}",
            i + 1
        );
        assert!(!p.contains("DRAFT"), "page {}: {p}", i + 1);
    }
    let all = pages.join(" ");
    // What ISO/IEC 17025 7.8.2 and 7.8.4 ask for.
    for want in [
        "Example Precision Stage Calibration Laboratory",
        "1 Example Road, Example Town",
        "Example Optics Ltd",
        "FPS-2026-0001",
        "Date of calibration 2026-12-13",
        "Date of issue 2026-12-14",
        "Capture settings",
        "The results relate only to the item calibrated.",
        "A. Metrologist, Head of laboratory, on 2026-12-14",
        "approximately 95 %",
        "Environmental conditions",
    ] {
        assert!(
            all.contains(want),
            "{want:?} missing from the PDF's text:\n{all}"
        );
    }
    for serial in [
        "SIM-4432-0001",
        "ECL202-EX-0001",
        "ECL202-EX-0002",
        "ECL202-EX-0003",
        "ECL202-EX-0004",
    ] {
        assert!(all.contains(serial), "{serial}");
    }
    for number in [
        "EX-DAQ-2026-001",
        "EX-ECL-2026-011",
        "EX-ECL-2026-014",
        "2027-06-02",
    ] {
        assert!(all.contains(number), "{number}");
    }
    // Every figure the report prints, in its printed form.
    let mut figures = 0;
    for run in &report.runs {
        let q = tables::quantities(run);
        for (value, unit, u) in [
            (&q.ratio, "", q.ratio_u.as_ref()),
            (&q.stroke_input_um, "µm", q.stroke_input_u.as_ref()),
            (&q.stroke_output_um, "µm", q.stroke_output_u.as_ref()),
        ] {
            let u = u.expect("a budget");
            let unit_sp = if unit.is_empty() {
                String::new()
            } else {
                format!(" {unit}")
            };
            let printed = format!("{value} ± {}{unit_sp} (GUM U, k = {}, 95 %)", u.u, u.k);
            assert!(all.contains(&printed), "{printed:?} missing:\n{all}");
            figures += 1;
        }
        for t in stagecal::report::error_subtables(run) {
            for (role, cells) in &t.rows {
                let row = format!("{role} {}", cells.join(" "));
                assert!(all.contains(&row), "{row:?} missing:\n{all}");
                figures += 3;
            }
        }
    }
    let w = report.workspace_um.unwrap();
    let wu = tables::workspace_u(&report).unwrap();
    let printed = format!(
        "{:.1} x {:.1} µm = {:.1} ± {} µm² (GUM U, k = {}, 95 %)",
        w.x, w.y, w.area_um2, wu.u, wu.k
    );
    assert!(all.contains(&printed), "{printed:?} missing:\n{all}");
    assert!(figures > 20, "{figures}");

    // The hashes: printed, in the document information, and the report embedded.
    let report_sha = format!("{:x}", sha2::Sha256::digest(&json_bytes));
    assert!(all.contains(&report_sha), "{report_sha}");
    assert!(stdout.contains(&report_sha), "{stdout}");
    for f in &files {
        assert!(all.contains(&sha256_file(f)), "{}", f.display());
    }
    let info = Command::new(&pdfinfo).arg(&pdf).output().unwrap();
    let info = text(&info.stdout);
    let field = |name: &str| {
        info.lines()
            .find_map(|l| l.strip_prefix(name))
            .map(|v| v.trim().to_string())
            .unwrap_or_default()
    };
    assert_eq!(field("Page size:"), "595.276 x 841.89 pts (A4)", "{info}");
    assert_eq!(field("Pages:"), n.to_string(), "{info}");
    assert!(info.contains(&report_sha), "Keywords: {info}");
    let out = dir.path().join("detached");
    std::fs::create_dir(&out).unwrap();
    let d = Command::new(&pdfdetach)
        .arg("-saveall")
        .arg("-o")
        .arg(&out)
        .arg(&pdf)
        .output()
        .unwrap();
    assert!(d.status.success(), "{}", text(&d.stderr));
    assert_eq!(std::fs::read(out.join("report.json")).unwrap(), json_bytes);

    // The same inputs make the same bytes.
    let again = dir.path().join("again.pdf");
    let o = signed(&again, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert_eq!(std::fs::read(&again).unwrap(), std::fs::read(&pdf).unwrap());
}

/// A register like the shipped one with `edit` applied to its text.
fn register(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let p = dir.join("assets-edited.toml");
    std::fs::write(&p, edit(std::fs::read_to_string(ASSETS).unwrap())).unwrap();
    p
}

#[test]
fn a_certificate_is_refused_rather_than_written_with_a_gap() {
    let test = "a_certificate_is_refused_rather_than_written_with_a_gap";
    let Some(pdftotext) = poppler(test, "pdftotext") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let files = recordings(dir.path());
    let pdf = dir.path().join("cert.pdf");
    let out = [
        "--out",
        pdf.to_str().unwrap(),
        "--number",
        "T-1",
        "--issued",
        "2026-12-14",
    ];
    let refused = |files: &[PathBuf], extra: &[&str], assets: Option<&Path>, want: &str| {
        let mut args = vec!["certificate"];
        args.extend(files.iter().map(|f| f.to_str().unwrap()));
        args.extend(["--assets", assets.map_or(ASSETS, |p| p.to_str().unwrap())]);
        args.extend(out);
        args.extend(extra);
        let o = run(dir.path(), &args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {want:?} not in {err}");
        assert!(!pdf.exists(), "{args:?} wrote a certificate");
    };
    // The shipped recordings name no sensor serial.
    let shipped = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/recordings/paper-x.mcap"
    ));
    refused(
        &[shipped],
        &[],
        None,
        "names no serial for the input sensor",
    );
    // A partial run: the recording cut short.
    let cut = dir.path().join("cut.mcap");
    let bytes = std::fs::read(&files[0]).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    refused(&[cut], &[], None, "partial run");
    // A file that cannot be used, beside one that can.
    refused(
        &[files[0].clone(), dir.path().join("none.mcap")],
        &[],
        None,
        "not used",
    );
    // An instrument past its due date on the day of the run (2026-12-13).
    let overdue = register(dir.path(), |t| {
        t.replacen(
            "due = 2027-06-02\nsensitivity_tolerance = 0.003\nlinearity_fs = 0.0009",
            "due = 2026-12-12\nsensitivity_tolerance = 0.003\nlinearity_fs = 0.0009",
            1,
        )
    });
    refused(
        &files,
        &[],
        Some(&overdue),
        "instrument ECL202-EX-0002 (x sensor (ai1)) was past its calibration due date 2026-12-12 on 2026-12-13",
    );
    // Allowed: written, exit 3, and every page says so.
    let mut args = vec!["certificate"];
    args.extend(files.iter().map(|f| f.to_str().unwrap()));
    args.extend(["--assets", overdue.to_str().unwrap(), "--allow-overdue"]);
    args.extend(out);
    let o = run(dir.path(), &args);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("ECL202-EX-0002 is overdue for calibration"),
        "{}",
        text(&o.stderr)
    );
    let p = pages(&pdftotext, &pdf);
    for page in &p {
        assert!(
            page.contains("WARNING: instrument ECL202-EX-0002"),
            "{page}"
        );
        assert!(page.contains("DRAFT: not authorised"), "{page}");
    }
    std::fs::remove_file(&pdf).unwrap();
    // A stage the register does not know.
    let no_stage = register(dir.path(), |t| {
        t.replace("id = \"FPS-01\"", "id = \"OTHER\"")
    });
    refused(
        &files,
        &[],
        Some(&no_stage),
        "stage \"FPS-01\" is not in the asset register",
    );
    // A sensor the register does not know.
    let no_sensor = register(dir.path(), |t| {
        t.replace("ECL202-EX-0003", "ECL202-EX-0099")
    });
    refused(
        &files,
        &[],
        Some(&no_sensor),
        "\"ECL202-EX-0003\" is not in the asset register",
    );
    // The issuer's inputs.
    // One recording, `out` with the value at `i` replaced.
    let first = |i: usize, value: &str| {
        let mut issue = out;
        issue[i] = value;
        let mut args = vec![
            "certificate",
            files[0].to_str().unwrap(),
            "--assets",
            ASSETS,
        ];
        args.extend(issue);
        run(dir.path(), &args)
    };
    let o = first(3, "T 1");
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("certificate number \"T 1\""),
        "{}",
        text(&o.stderr)
    );
    let o = run(
        dir.path(),
        &[
            "certificate",
            files[0].to_str().unwrap(),
            "--assets",
            ASSETS,
            "--out",
            pdf.to_str().unwrap(),
            "--number",
            "T-1",
            "--issued",
            "2026-12-12",
        ],
    );
    assert!(
        text(&o.stderr).contains("before the last date of calibration 2026-12-13"),
        "{}",
        text(&o.stderr)
    );
    // A byte-identical copy is not a second run; two files of one name are not
    // told apart by the certificate, which names its recordings by file name.
    let copy = dir.path().join("copy.mcap");
    std::fs::copy(&files[0], &copy).unwrap();
    refused(&[files[0].clone(), copy], &[], None, "are the same session");
    let sub = dir.path().join("sub");
    std::fs::create_dir(&sub).unwrap();
    std::fs::copy(&files[1], sub.join("paper-x.mcap")).unwrap();
    refused(
        &[files[0].clone(), sub.join("paper-x.mcap")],
        &[],
        None,
        "a second recording named paper-x.mcap",
    );
    // Text its font cannot print is refused, not printed as `?`.
    let unicode = register(dir.path(), |t| t.replace("Example Optics Ltd", "光学 Ltd"));
    refused(
        &files,
        &[],
        Some(&unicode),
        "stage.owner \"光学 Ltd\" has characters the certificate's font cannot print",
    );
    refused(
        &files,
        &["--authorised-by", "张伟", "--signer-role", "Head"],
        None,
        "the signer's name \"张伟\" has characters",
    );
    // An instrument calibrated only after the run.
    let later = register(dir.path(), |t| {
        t.replacen("date = 2026-06-02\ndue = 2027-06-02\nsensitivity_tolerance = 0.003\nlinearity_fs = 0.0009", "date = 2027-01-01\ndue = 2027-06-02\nsensitivity_tolerance = 0.003\nlinearity_fs = 0.0009", 1)
    });
    refused(
        &files,
        &[],
        Some(&later),
        "instrument ECL202-EX-0002 (x sensor (ai1)) was calibrated on 2027-01-01, after",
    );
    // A certificate that would replace itself, a date of issue after today, a
    // register that cannot be read.
    refused(
        &files,
        &["--replaces", "T-1"],
        None,
        "replaces \"T-1\": the number of another certificate",
    );
    let o = first(5, "2099-01-01");
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("2099-01-01 is after today"),
        "{}",
        text(&o.stderr)
    );
    let missing = dir.path().join("none.toml");
    refused(&files, &[], Some(&missing), "none.toml");
    let o = run(
        dir.path(),
        &[
            "replay",
            files[0].to_str().unwrap(),
            "--assets",
            missing.to_str().unwrap(),
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(2),
        "replay --assets of no file: {}",
        text(&o.stderr)
    );
    // An existing output is kept without --force.
    std::fs::write(&pdf, b"earlier").unwrap();
    let o = certificate(dir.path(), &files, &out);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert_eq!(std::fs::read(&pdf).unwrap(), b"earlier");
}

#[test]
fn verify_holds_for_a_certificate_and_names_each_change() {
    let dir = tempfile::tempdir().unwrap();
    let files = recordings(dir.path());
    let pdf = dir.path().join("cert.pdf");
    let json = dir.path().join("report.json");
    let o = certificate(
        dir.path(),
        &files,
        &[
            "--out",
            pdf.to_str().unwrap(),
            "--number",
            "V-1",
            "--issued",
            "2026-12-14",
            "--report-out",
            json.to_str().unwrap(),
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let verify = |doc: &Path, recs: &[&Path], assets: bool| {
        let mut args = vec!["verify".to_string(), doc.display().to_string()];
        args.extend(recs.iter().map(|p| p.display().to_string()));
        if assets {
            args.extend(["--assets".to_string(), ASSETS.to_string()]);
        }
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        run(dir.path(), &a)
    };
    let [x, y] = [files[0].as_path(), files[1].as_path()];
    // All holds, for the certificate and for the report.
    for doc in [&pdf, &json] {
        let o = verify(doc, &[x, y], true);
        let out = text(&o.stdout);
        assert_eq!(o.status.code(), Some(0), "{out}{}", text(&o.stderr));
        assert!(out.ends_with("all holds\n"), "{out}");
        assert!(!out.contains("DIFFERS"), "{out}");
    }
    let differs = |o: &Output, want: &str| {
        let out = text(&o.stdout);
        assert_eq!(o.status.code(), Some(4), "{want}: {out}{}", text(&o.stderr));
        assert!(out.contains(want), "{want:?} not in\n{out}");
        assert!(
            out.ends_with("NOT VERIFIED: what DIFFERS above does not hold\n"),
            "{out}"
        );
    };
    // A recording with one bit flipped (in its last chunk's data, so that it still
    // replays, and in its summary CRC too: both are found).
    let flipped = dir.path().join("flipped.mcap");
    let mut b = std::fs::read(x).unwrap();
    let at = b.len() * 3 / 4;
    b[at] ^= 0x01;
    std::fs::write(&flipped, &b).unwrap();
    differs(&verify(&pdf, &[&flipped, y], true), "recording 1");
    differs(
        &verify(&pdf, &[&flipped, y], true),
        "; the certificate states",
    );
    // The recordings in the wrong order, or one missing.
    differs(&verify(&pdf, &[y, x], true), "recording 1");
    differs(
        &verify(&pdf, &[x], true),
        "the certificate rests on 2 recordings (paper-x.mcap, paper-y.mcap); 1 given",
    );
    // Without the register the budgets are not the certificates': said, with the hint.
    // A certificate needs its register (its pages print the register's lab, item and
    // instruments); a report without it says what is missing.
    let o = verify(&pdf, &[x, y], false);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stdout));
    assert!(text(&o.stderr)
        .contains("--assets: a certificate is verified with the asset register it was made with"));
    differs(
        &verify(&json, &[x, y], false),
        "give the asset register with --assets",
    );
    // The recordings read from elsewhere, under their names: all holds.
    let elsewhere = dir.path().join("elsewhere");
    std::fs::create_dir(&elsewhere).unwrap();
    for f in [x, y] {
        std::fs::copy(f, elsewhere.join(f.file_name().unwrap())).unwrap();
    }
    let o = verify(
        &pdf,
        &[
            &elsewhere.join("paper-x.mcap"),
            &elsewhere.join("paper-y.mcap"),
        ],
        true,
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stdout));
    // A page edited (a printed figure, the same length), and a banner removed: the
    // embedded files and hashes still agree, the pages do not.
    let genuine = std::fs::read(&pdf).unwrap();
    let q = stagecal::report::tables::quantities(
        &serde_json::from_slice::<Report>(&std::fs::read(&json).unwrap())
            .unwrap()
            .runs[0],
    );
    // `<302E33…B120` (`0.31277 ± `): a line with a byte above 127 is a hex string.
    let mut printed = format!("{} ", q.ratio).into_bytes();
    printed.push(0xB1);
    let hex: String = printed.iter().map(|b| format!("{b:02X}")).collect();
    let at = genuine
        .windows(hex.len() + 1)
        .position(|w| w[0] == b'<' && &w[1..] == hex.as_bytes())
        .expect("the ratio is printed");
    // Its fifth character's low hex digit: `2` (0x32) becomes `3`.
    let mut edited = genuine.clone();
    let d = at + 1 + 4 * 2 + 1;
    edited[d] = if edited[d] == b'9' {
        b'8'
    } else {
        edited[d] + 1
    };
    let page = dir.path().join("page.pdf");
    std::fs::write(&page, &edited).unwrap();
    differs(
        &verify(&page, &[x, y], true),
        "the certificate's pages are not what stagecal makes",
    );
    let banner = b"SIMULATED (physics twin)";
    let mut edited = genuine.clone();
    while let Some(p) = edited.windows(banner.len()).position(|w| w == banner) {
        edited[p..p + banner.len()].copy_from_slice(b"                        ");
    }
    std::fs::write(&page, &edited).unwrap();
    differs(
        &verify(&page, &[x, y], true),
        "the certificate's pages are not what stagecal makes",
    );
    // An edited figure in the report.
    let report = std::fs::read_to_string(&json).unwrap();
    let v: serde_json::Value = serde_json::from_str(&report).unwrap();
    let slope = v["runs"][0]["ratio"]["slope"].as_f64().unwrap();
    let edited = dir.path().join("edited.json");
    std::fs::write(
        &edited,
        report.replacen(&format!("{slope}"), &format!("{}", slope + 1e-6), 1),
    )
    .unwrap();
    differs(
        &verify(&edited, &[x, y], true),
        "at runs[0].ratio.slope the document says",
    );
    // The certificate's embedded report edited: its hash no longer holds.
    let mut b = std::fs::read(&pdf).unwrap();
    let pos = b.windows(6).position(|w| w == b"\"runs\"").unwrap();
    b[pos + 1] = b'R';
    let tampered = dir.path().join("tampered.pdf");
    std::fs::write(&tampered, &b).unwrap();
    let o = verify(&tampered, &[x, y], true);
    // Its report no longer parses as report v1 (a key renamed): unusable, exit 2.
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stdout));
    let mut b = std::fs::read(&pdf).unwrap();
    let pos = b.windows(8).position(|w| w == b"\"slope\":").unwrap();
    let digit = pos
        + 8
        + b[pos + 8..]
            .iter()
            .position(|c| c.is_ascii_digit())
            .unwrap()
        + 3;
    b[digit] = if b[digit] == b'9' { b'8' } else { b[digit] + 1 };
    std::fs::write(&tampered, &b).unwrap();
    differs(
        &verify(&tampered, &[x, y], true),
        "the embedded report.json has SHA-256",
    );
    // A certificate states its own capture settings: verify uses them, and refuses
    // others given.
    let o = run(
        dir.path(),
        &[
            "verify",
            pdf.to_str().unwrap(),
            x.to_str().unwrap(),
            y.to_str().unwrap(),
            "--assets",
            ASSETS,
            "--band-um",
            "0.1",
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stdout));
    assert!(
        text(&o.stderr).contains("a certificate states its own capture settings"),
        "{}",
        text(&o.stderr)
    );
    // What certificate.json states, edited with the pages to match (the same length),
    // and the stated hashes and file id made consistent again: the settings, the
    // version, the date of issue.
    let forged = |pairs: &[(&str, &str)]| {
        let mut b = std::fs::read(&pdf).unwrap();
        for (from, to) in pairs {
            assert_eq!(from.len(), to.len());
            let mut at = 0;
            while let Some(p) = b[at..]
                .windows(from.len())
                .position(|w| w == from.as_bytes())
            {
                b[at + p..at + p + from.len()].copy_from_slice(to.as_bytes());
                at += p + from.len();
            }
        }
        let f = dir.path().join("forged.pdf");
        std::fs::write(&f, &b).unwrap();
        f
    };
    let f = forged(&[
        ("\"0.05\"", "\"0.07\""),
        ("band_um = 0.05", "band_um = 0.07"),
    ]);
    differs(
        &verify(&f, &[x, y], true),
        "it names stagecal 0.1.0 (analysis 0.1.0+574c652b54507274)",
    );
    let f = forged(&[("stagecal 0.1.0 (analysis", "stagecal 9.9.9 (analysis")]);
    differs(&verify(&f, &[x, y], true), "it names stagecal 9.9.9");
    let f = forged(&[("2026-12-14", "2099-12-14")]);
    differs(
        &verify(&f, &[x, y], true),
        "it is dated 2099-12-14, after today",
    );
    // A certificate made with other capture settings verifies as it is.
    let other = dir.path().join("other.pdf");
    let o = certificate(
        dir.path(),
        &files,
        &[
            "--out",
            other.to_str().unwrap(),
            "--number",
            "V-2",
            "--issued",
            "2026-12-14",
            "--band-um",
            "0.1",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let o = verify(&other, &[x, y], true);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stdout));
    // Not a certificate.
    let o = verify(x, &[x], true);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
}

#[test]
fn the_nightly_report_budgets_named_instruments_with_the_register() {
    let dir = tempfile::tempdir().unwrap();
    let recs = dir.path().join("recs");
    std::fs::create_dir(&recs).unwrap();
    recordings(&recs);
    std::fs::remove_file(recs.join("twin.toml")).unwrap();
    let out = dir.path().join("reports");
    let o = run(
        dir.path(),
        &[
            "report",
            "--since",
            "24h",
            "--recordings",
            recs.to_str().unwrap(),
            "--data",
            dir.path().join("var").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--format",
            "json",
            "--assets",
            ASSETS,
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let day = std::fs::read_dir(&out)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let json = std::fs::read_to_string(day.join("report.json")).unwrap();
    assert_eq!(
        json.matches(
            "certificates EX-DAQ-2026-001 (SIM-4432-0001), EX-ECL-2026-011 (ECL202-EX-0001)"
        )
        .count(),
        2,
        "both runs' budgets name the certificates"
    );
    // A bad register is refused before anything is replayed or written.
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[lab]\nname = \"L\"\n").unwrap();
    let o = run(
        dir.path(),
        &[
            "report",
            "--since",
            "24h",
            "--recordings",
            recs.to_str().unwrap(),
            "--data",
            dir.path().join("var2").to_str().unwrap(),
            "--out",
            dir.path().join("r2").to_str().unwrap(),
            "--assets",
            bad.to_str().unwrap(),
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("bad.toml"), "{}", text(&o.stderr));
    assert!(!dir.path().join("r2").exists());
}
