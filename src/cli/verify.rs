//! `stagecal verify`: a certificate's (or a report's) claims checked against the
//! recordings it rests on, each check one line, exit 4 when one does not hold.

use crate::certificate::{self, verify};
use crate::outcome::{Outcome, Unusable};
use crate::render::Render;
use sha2::Digest;
use std::path::PathBuf;

/// `stagecal verify`.
#[derive(Debug, clap::Args)]
pub struct VerifyArgs {
    /// A certificate (PDF) or a report (report v1 JSON) stagecal wrote.
    #[arg(required_unless_present = "store")]
    pub document: Option<PathBuf>,
    /// The recordings it rests on, in the order it names them.
    #[arg(required_unless_present = "store")]
    pub recordings: Vec<PathBuf>,
    /// Instead of a document: the daemon's results store (its `[daemon] data_dir`):
    /// its audit log's hash chain, each issued certificate against its hash, the log's
    /// record of its issue and the analysis revisions it names, and each stored run
    /// against its revisions. With the daemon's `--config`, also each certified
    /// recording's bytes and each stored run analysed again from its recording.
    #[arg(long, value_name = "DATA_DIR", conflicts_with_all = ["document", "assets", "stage", "instruments"])]
    pub store: Option<PathBuf>,
    /// With --store: the newest hash an earlier `verify --store` printed, which the
    /// log must still hold (a log cut or written again after it does not).
    #[arg(long, value_name = "HASH", requires = "store")]
    pub expect: Option<String>,
    /// The asset register the report was made with (its budgets name certificates).
    #[arg(long, value_name = "FILE")]
    pub assets: Option<PathBuf>,
    /// How the report was made.
    #[command(flatten)]
    pub analysis: super::certificate::AnalysisArgs,
}

/// The largest document read whole.
const MAX_DOCUMENT: u64 = 256 << 20;

fn hex(bytes: &[u8]) -> String {
    certificate::hex(bytes)
}

/// Runs `stagecal verify`.
pub fn run(args: &VerifyArgs) -> anyhow::Result<Outcome> {
    if let Some(dir) = &args.store {
        return super::verify_store::run(dir, args.expect.as_deref(), &args.analysis);
    }
    let Some(doc) = &args.document else {
        return Err(
            Unusable::new("verify", "give a document and its recordings, or --store").into(),
        );
    };
    let unusable = |why: String| Unusable::new(format!("{}", doc.display()), why);
    let meta = std::fs::metadata(doc).map_err(|e| unusable(e.to_string()))?;
    if !meta.is_file() || meta.len() > MAX_DOCUMENT {
        return Err(unusable(format!(
            "not a regular file of at most {} MiB",
            MAX_DOCUMENT >> 20
        ))
        .into());
    }
    let bytes = std::fs::read(doc).map_err(|e| unusable(e.to_string()))?;
    crate::outcome::watch_signals();
    let mut lines: Vec<(bool, String)> = Vec::new();
    let pdf = bytes.starts_with(b"%PDF-");
    // A certificate: its facts (and so the names of its recordings); a report: the
    // names its runs give.
    let (stated, facts) = if pdf {
        if args.assets.is_none() {
            return Err(Unusable::new(
                "--assets",
                "a certificate is verified with the asset register it was made with (its pages print the register's lab, item and instruments)",
            )
            .into());
        }
        let s = verify::read_pdf(&bytes).map_err(|e| unusable(e.to_string()))?;
        let facts: certificate::Facts = serde_json::from_slice(&s.facts_json)
            .map_err(|e| unusable(format!("its certificate.json cannot be read: {e}")))?;
        let sha = hex(&sha2::Sha256::digest(&s.report_json));
        lines.push((
            sha == s.report_sha256,
            if sha == s.report_sha256 {
                format!("the embedded report.json has the SHA-256 the certificate states ({sha})")
            } else {
                format!(
                    "the embedded report.json has SHA-256 {sha}; the certificate states {}",
                    s.report_sha256
                )
            },
        ));
        (s, Some(facts))
    } else {
        (
            verify::Stated {
                report_sha256: hex(&sha2::Sha256::digest(&bytes)),
                report_json: bytes.clone(),
                facts_json: Vec::new(),
                recording_sha256: Vec::new(),
            },
            None,
        )
    };
    let report: crate::report::Report = serde_json::from_slice(&stated.report_json)
        .map_err(|e| unusable(format!("its report is not report v1 JSON: {e}")))?;
    let names: Vec<String> = match &facts {
        Some(f) => f.recordings.iter().map(|r| r.name.clone()).collect(),
        None => report.runs.iter().map(|r| r.recording.clone()).collect(),
    };
    let n = names.len();
    let given = args.recordings.len();
    if n != given {
        lines.push((
            false,
            format!(
                "the {} rests on {n} recording{} ({}); {given} given",
                if pdf { "certificate" } else { "report" },
                if n == 1 { "" } else { "s" },
                names.join(", ")
            ),
        ));
    }
    let mut hashed = Vec::new();
    for (i, path) in args.recordings.iter().enumerate() {
        let (got, size) = crate::datadir::inputs::sha256_file(path)
            .map_err(|e| Unusable::new(path.display().to_string(), e))?;
        if let Some(want) = facts.as_ref().and_then(|f| f.recordings.get(i)) {
            lines.push((
                got == want.sha256,
                if got == want.sha256 {
                    format!(
                        "recording {} {} ({}): SHA-256 {got}, as stated",
                        i + 1,
                        want.name,
                        path.display()
                    )
                } else {
                    format!(
                        "recording {} {} ({}): SHA-256 {got}; the certificate states {}",
                        i + 1,
                        want.name,
                        path.display(),
                        want.sha256
                    )
                },
            ));
        }
        hashed.push(certificate::Hashed {
            name: names
                .get(i)
                .cloned()
                .unwrap_or_else(|| path.display().to_string()),
            sha256: got,
            bytes: size,
            // The store's revision is the certificate's fact, not the file's: kept as
            // stated, so that the pages are made again as they were printed.
            revision: facts
                .as_ref()
                .and_then(|f| f.recordings.get(i))
                .and_then(|r| r.revision),
        });
    }
    // The report again from the recordings, named as the document names them, with
    // the capture settings a certificate states (a report's: those given here).
    let capture = match &facts {
        Some(f) => {
            let given = args.analysis.capture.given();
            if args.analysis.config.is_some() || !given.is_empty() {
                return Err(Unusable::new(
                    args.analysis
                        .config
                        .as_ref()
                        .map_or_else(|| given.join(", "), |_| "--config".to_string()),
                    "a certificate states its own capture settings, which verify uses; --config and the capture flags are for a report JSON",
                )
                .into());
            }
            match certificate::stated_capture(f) {
                Ok(c) => c,
                Err(why) => {
                    lines.push((false, format!("its capture settings cannot be used: {why}")));
                    crate::align::CaptureConfig::default()
                }
            }
        }
        None => args
            .analysis
            .capture
            .resolve(args.analysis.config.as_deref())?,
    };
    let software = crate::pipeline::reanalyze::software(&capture);
    if let Some(f) = &facts {
        lines.push((
            f.software == software,
            if f.software == software {
                format!("it was made by this software with the settings it states: {software}")
            } else {
                format!(
                    "it names {}; this stagecal with the settings it states is {software} (made by another version, or its settings or version edited)",
                    f.software
                )
            },
        ));
        let today = chrono::Local::now().date_naive().to_string();
        if f.issued > today {
            lines.push((
                false,
                format!("it is dated {}, after today {today}", f.issued),
            ));
        }
    }
    let mut finishing = crate::run::Finishing::load(
        args.analysis.stage.as_deref(),
        args.analysis.instruments.as_deref(),
    )?
    .assets(args.assets.as_deref())
    .map_err(|e| Unusable::new("--assets", e))?;
    if pdf {
        finishing = finishing.named_by_file_name();
    }
    let names_certificates = report.runs.iter().any(|r| {
        r.uncertainty
            .as_ref()
            .is_some_and(|u| u.inputs.instruments.starts_with("certificates "))
    });
    let names_given = (n == given).then_some(names.as_slice());
    let again =
        super::commands::replay_report(&args.recordings, &capture, 0, &finishing, names_given)?;
    let mut recomputed = None;
    match again {
        None => lines.push((
            false,
            "no recording given could be replayed (each said why on stderr)".into(),
        )),
        Some((again, _fetched)) => {
            let json = again
                .render(
                    crate::render::Format::Json,
                    &crate::render::Options::default(),
                )?
                .whole();
            if json.as_bytes() == stated.report_json.as_slice() {
                lines.push((
                    true,
                    "the report recomputed from the recordings is the stated one, byte for byte"
                        .into(),
                ));
            } else {
                let a: serde_json::Value = serde_json::from_slice(&stated.report_json)?;
                let b: serde_json::Value = serde_json::from_str(&json)?;
                let at = verify::first_difference(&a, &b).map_or_else(
                    || "they differ in their bytes only (the same values)".to_string(),
                    |(path, x, y)| {
                        format!("at {path} the document says {x}, the recordings give {y}")
                    },
                );
                let hint = if names_certificates && args.assets.is_none() {
                    " (its budgets name instrument certificates: give the asset register with --assets)"
                } else {
                    ""
                };
                lines.push((
                    false,
                    format!("the report recomputed from the recordings differs: {at}{hint}"),
                ));
            }
            recomputed = Some((again, json));
        }
    }
    // Every page: the certificate made again from the recordings, the register and
    // its facts is the document given, byte for byte.
    if let (Some(f), Some((again, json)), Some(assets), true) =
        (&facts, recomputed, args.assets.as_ref(), n == given)
    {
        let register =
            crate::run::inputs::assets(assets).map_err(|e| Unusable::new("--assets", e))?;
        // Made again with the settings as this stagecal prints them: a fact edited in
        // certificate.json is printed otherwise, or gives another report.
        let method = certificate::Method {
            software: software.clone(),
            capture: certificate::capture_settings(&capture),
        };
        let made = f.parts().and_then(|(issue, _, _)| {
            certificate::build(
                &again,
                &register,
                &issue,
                &method,
                &hashed,
                json.into_bytes(),
            )
        });
        match made {
            Ok(d) if certificate::pdf::render(&d).0 == bytes => lines.push((
                true,
                "every page is what stagecal makes from these recordings, this register and the certificate's facts, byte for byte".into(),
            )),
            Ok(_) => lines.push((
                false,
                format!(
                    "the certificate's pages are not what stagecal makes from these recordings, this register and its facts: edited after it was made, made with another register, or by another version than this one ({}; the certificate names {})",
                    format_args!("stagecal {}", env!("CARGO_PKG_VERSION")),
                    f.software
                ),
            )),
            Err(e) => lines.push((false, format!("the certificate cannot be made again from them: {e}"))),
        }
    }
    crate::outcome::interrupted()?;
    said(&doc.display().to_string(), &lines)
}

/// The checks of `what`, one line each (`ok` or `DIFFERS`), and the verdict: exit 0
/// when all hold, 4 when one does not.
fn said(what: &str, lines: &[(bool, String)]) -> anyhow::Result<Outcome> {
    said_with(what, lines, &[])
}

/// [`said`], with what could not be checked (`not checked`, one line each): the
/// verdict says it covers only the rest.
pub(super) fn said_with(
    what: &str,
    lines: &[(bool, String)],
    unchecked: &[String],
) -> anyhow::Result<Outcome> {
    crate::outln!("verify {what}:")?;
    for (ok, line) in lines {
        crate::outln!("  {:<12}{line}", if *ok { "ok" } else { "DIFFERS" })?;
    }
    for line in unchecked {
        crate::outln!("  {:<12}{line}", "not checked")?;
    }
    let all = lines.iter().all(|(ok, _)| *ok);
    crate::outln!(
        "{}",
        match (all, unchecked.len()) {
            (true, 0) => "all holds".to_string(),
            (true, n) => format!("all that was checked holds ({n} not checked, above)"),
            (false, _) => "NOT VERIFIED: what DIFFERS above does not hold".to_string(),
        }
    )?;
    // A check that could not be made is no check that held: what was asked is not all
    // verified, and a script must not read it as verified (exit 3, as a warning).
    Ok(match (all, unchecked.is_empty()) {
        (false, _) => Outcome::Mismatch,
        (true, true) => Outcome::Ok,
        (true, false) => Outcome::Warnings,
    })
}
