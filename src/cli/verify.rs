//! `stagecal verify`: a certificate's (or a report's) claims checked against the
//! recordings it rests on, each check one line, exit 4 when one does not hold.

use super::capture::CaptureFlags;
use crate::certificate::{self, verify};
use crate::outcome::{Outcome, Unusable};
use crate::render::Render;
use sha2::Digest;
use std::path::PathBuf;

/// `stagecal verify`.
#[derive(Debug, clap::Args)]
pub struct VerifyArgs {
    /// A certificate (PDF) or a report (report v1 JSON) stagecal wrote.
    pub document: PathBuf,
    /// The recordings it rests on, in the order it names them.
    #[arg(required = true)]
    pub recordings: Vec<PathBuf>,
    /// The asset register the report was made with (its budgets name certificates).
    #[arg(long, value_name = "FILE")]
    pub assets: Option<PathBuf>,
    /// A TOML file whose `[capture]` section sets the capture parameters.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Stage description for Table 3 (default: the embedded deploy/stage.toml).
    #[arg(long)]
    pub stage: Option<PathBuf>,
    /// Instrument figures (default: the embedded deploy/instruments.toml).
    #[arg(long)]
    pub instruments: Option<PathBuf>,
    /// Capture parameters, overriding the config file.
    #[command(flatten)]
    pub capture: CaptureFlags,
}

/// The largest document read whole.
const MAX_DOCUMENT: u64 = 256 << 20;

fn hex(bytes: &[u8]) -> String {
    certificate::hex(bytes)
}

/// Runs `stagecal verify`.
pub fn run(args: &VerifyArgs) -> anyhow::Result<Outcome> {
    let doc = &args.document;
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
    let stated = if pdf {
        let s = verify::read_pdf(&bytes).map_err(|e| unusable(e.to_string()))?;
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
        let printed = find(&bytes, s.report_sha256.as_bytes());
        lines.push((
            printed,
            if printed {
                "the certificate's pages print that SHA-256".to_string()
            } else {
                "the certificate's pages do not print the SHA-256 its information states"
                    .to_string()
            },
        ));
        s
    } else {
        verify::Stated {
            report_sha256: hex(&sha2::Sha256::digest(&bytes)),
            report_json: bytes.clone(),
            recording_sha256: Vec::new(),
        }
    };
    let report: crate::report::Report = serde_json::from_slice(&stated.report_json)
        .map_err(|e| unusable(format!("its report is not report v1 JSON: {e}")))?;
    let n = report.runs.len();
    if n != args.recordings.len() {
        lines.push((
            false,
            format!(
                "the {} rests on {n} recording{}; {} given",
                if pdf { "certificate" } else { "report" },
                if n == 1 { "" } else { "s" },
                args.recordings.len()
            ),
        ));
    }
    if pdf {
        for (i, (path, want)) in args
            .recordings
            .iter()
            .zip(&stated.recording_sha256)
            .enumerate()
        {
            let got = crate::datadir::inputs::sha256_file(path)
                .map(|(h, _)| h)
                .map_err(|e| Unusable::new(path.display().to_string(), e))?;
            lines.push((
                got == *want,
                if got == *want {
                    format!(
                        "recording {} {}: SHA-256 {got}, as stated",
                        i + 1,
                        path.display()
                    )
                } else {
                    format!(
                        "recording {} {}: SHA-256 {got}; the certificate states {want}",
                        i + 1,
                        path.display()
                    )
                },
            ));
        }
    }
    // The report again from the recordings, named as the document names them.
    let capture = args.capture.resolve(args.config.as_deref())?;
    let finishing =
        crate::run::Finishing::load(args.stage.as_deref(), args.instruments.as_deref())?
            .assets(args.assets.as_deref())?;
    let names_certificates = report.runs.iter().any(|r| {
        r.uncertainty
            .as_ref()
            .is_some_and(|u| u.inputs.instruments.starts_with("certificates "))
    });
    match super::commands::replay_report(&args.recordings, &capture, 0, &finishing)? {
        None => lines.push((false, "no recording given could be replayed".into())),
        Some((mut again, _fetched)) => {
            for (run, stated_run) in again.runs.iter_mut().zip(&report.runs) {
                run.recording = stated_run.recording.clone();
            }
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
        }
    }
    crate::outcome::interrupted()?;
    let all = lines.iter().all(|(ok, _)| *ok);
    crate::outln!("verify {}:", doc.display())?;
    for (ok, line) in &lines {
        crate::outln!("  {:<8}{line}", if *ok { "ok" } else { "DIFFERS" })?;
    }
    crate::outln!(
        "{}",
        if all {
            "all holds"
        } else {
            "NOT VERIFIED: what DIFFERS above does not hold"
        }
    )?;
    Ok(if all { Outcome::Ok } else { Outcome::Mismatch })
}

fn find(hay: &[u8], needle: &[u8]) -> bool {
    hay.windows(needle.len()).any(|w| w == needle)
}
