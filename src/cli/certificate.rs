//! `stagecal certificate`: recordings replayed and finished with the lab's asset
//! register, then the certificate of their report (`certificate::build`) written as
//! PDF, whole or not at all.

use super::capture::CaptureFlags;
use crate::certificate::{self, Hashed, Issue, Method, Signer};
use crate::datadir::outputs::Plan;
use crate::outcome::{Outcome, Unusable};
use crate::render::Render;
use anyhow::Context;
use std::path::PathBuf;

/// `stagecal certificate`.
#[derive(Debug, clap::Args)]
pub struct CertificateArgs {
    /// The complete runs the certificate rests on (one stage; one run per recording).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// The lab's asset register (deploy/assets.toml): the lab, the stage by the id
    /// its recordings name, every instrument by serial with its certificate.
    #[arg(long, value_name = "FILE")]
    pub assets: PathBuf,
    /// Where to write the PDF.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// The certificate's unique number (1 to 64 of A-Z a-z 0-9 . _ / -).
    #[arg(long)]
    pub number: String,
    /// The date of issue, YYYY-MM-DD (default: today, local time).
    #[arg(long, value_name = "DATE")]
    pub issued: Option<String>,
    /// Who authorises the certificate (with --signer-role); without both, the
    /// certificate is a draft and says so on every page.
    #[arg(long, value_name = "NAME", requires = "signer_role")]
    pub authorised_by: Option<String>,
    /// The authoriser's role (the authority to sign), e.g. "Head of laboratory".
    #[arg(long, value_name = "ROLE", requires = "authorised_by")]
    pub signer_role: Option<String>,
    /// The number of the certificate this one corrects (it names it, ISO/IEC 17025
    /// 7.8.8).
    #[arg(long, value_name = "NUMBER")]
    pub replaces: Option<String>,
    /// Issue even though an instrument was past its calibration due date on a run's
    /// day (every page then says which and when; exit 3).
    #[arg(long)]
    pub allow_overdue: bool,
    /// Also write the report the certificate rests on (report v1 JSON, the bytes its
    /// SHA-256 is of; the PDF embeds the same as report.json).
    #[arg(long, value_name = "FILE")]
    pub report_out: Option<PathBuf>,
    /// Replace an output that already exists as a file.
    #[arg(long)]
    pub force: bool,
    /// How the report is made (`verify` takes the same).
    #[command(flatten)]
    pub analysis: AnalysisArgs,
}

/// How the report a certificate rests on is made: the same for `certificate` and for
/// `verify`, which makes it again.
#[derive(Debug, clap::Args)]
pub struct AnalysisArgs {
    /// A TOML file whose `[capture]` section sets the capture parameters.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Stage description for Table 3 (default: the embedded deploy/stage.toml).
    #[arg(long)]
    pub stage: Option<PathBuf>,
    /// Figures for what no instrument certificate states (alignment, drift; default:
    /// the embedded deploy/instruments.toml).
    #[arg(long)]
    pub instruments: Option<PathBuf>,
    /// Capture parameters, overriding the config file.
    #[command(flatten)]
    pub capture: CaptureFlags,
}

/// A free-text field of the certificate: 1 to 120 characters, no control character.
fn text(flag: &str, v: &str) -> anyhow::Result<String> {
    let t = v.trim();
    if t.is_empty() || t.chars().count() > 120 || t.chars().any(char::is_control) {
        return Err(Unusable::new(
            flag.to_string(),
            format!("{v:?}: must be 1 to 120 characters, none of them a control character"),
        )
        .into());
    }
    Ok(t.to_string())
}

/// The file name of each recording (of a URL, its last part), each once.
pub(super) fn recording_names(files: &[PathBuf]) -> anyhow::Result<Vec<String>> {
    let mut names: Vec<String> = Vec::new();
    for f in files {
        let shown = f.display().to_string();
        let name = shown.rsplit('/').next().unwrap_or(&shown).to_string();
        if name.is_empty() {
            return Err(Unusable::new(shown, "names no file").into());
        }
        if names.contains(&name) {
            return Err(Unusable::new(
                shown,
                format!("a second recording named {name}: a certificate names its recordings by their file names, each once"),
            )
            .into());
        }
        names.push(name);
    }
    Ok(names)
}

/// Runs `stagecal certificate`.
pub fn run(args: &CertificateArgs) -> anyhow::Result<Outcome> {
    let mut plan = Plan::new();
    plan.force(args.force);
    for f in &args.files {
        plan.input("", f);
    }
    for (flag, p) in [
        ("--assets", Some(&args.assets)),
        ("--config", args.analysis.config.as_ref()),
        ("--stage", args.analysis.stage.as_ref()),
        ("--instruments", args.analysis.instruments.as_ref()),
    ] {
        if let Some(p) = p {
            plan.input(flag, p);
        }
    }
    plan.output("--out", &args.out);
    if let Some(r) = &args.report_out {
        plan.output("--report-out", r);
    }
    super::commands::check(&plan)?;
    let issued = match &args.issued {
        Some(d) => chrono::NaiveDate::parse_from_str(d, "%Y-%m-%d")
            .ok()
            .filter(|p| p.format("%Y-%m-%d").to_string() == *d)
            .ok_or_else(|| Unusable::new("--issued", format!("{d:?}: a date, YYYY-MM-DD")))?,
        None => chrono::Local::now().date_naive(),
    };
    if issued > chrono::Local::now().date_naive() {
        return Err(Unusable::new(
            "--issued",
            format!(
                "{issued} is after today: a certificate is issued on or before the day it is made"
            ),
        )
        .into());
    }
    let authorised = match (&args.authorised_by, &args.signer_role) {
        (Some(n), Some(r)) => Some(Signer {
            name: text("--authorised-by", n)?,
            role: text("--signer-role", r)?,
        }),
        _ => None,
    };
    let replaces = args
        .replaces
        .as_deref()
        .map(|r| text("--replaces", r))
        .transpose()?;
    crate::outcome::watch_signals();
    let capture = args
        .analysis
        .capture
        .resolve(args.analysis.config.as_deref())?;
    let finishing = crate::run::Finishing::load(
        args.analysis.stage.as_deref(),
        args.analysis.instruments.as_deref(),
    )?
    .named_by_file_name()
    .assets(Some(&args.assets))
    .map_err(|e| Unusable::new("--assets", e))?;
    // The runs named by their files' names: the report (and so the certificate) is
    // the same whatever directory the recordings are read from, which is how
    // `verify` makes it again.
    let names = recording_names(&args.files)?;
    let Some(assets) = finishing.register().cloned() else {
        anyhow::bail!("the asset register was read but is not held");
    };
    let Some((report, fetched)) =
        super::commands::replay_report(&args.files, &capture, 0, &finishing, Some(&names))?
    else {
        return Ok(Outcome::Unusable);
    };
    // Every recording given is one the certificate rests on: one not used (unreadable,
    // given twice) would leave a certificate that looks whole and is not.
    if let Some(w) = report.warnings.first() {
        return Err(Unusable::new(
            "certificate",
            format!("no certificate: it rests on every recording given, each once: {w}"),
        )
        .into());
    }
    let json = report
        .render(
            crate::render::Format::Json,
            &crate::render::Options::default(),
        )?
        .whole();
    let mut recordings = Vec::new();
    for (run, path) in report.runs.iter().zip(&fetched.paths) {
        let (sha256, bytes) = crate::datadir::inputs::sha256_file(path)
            .map_err(|e| Unusable::new(format!("reading {}", run.recording), e))?;
        recordings.push(Hashed {
            name: run.recording.clone(),
            sha256,
            bytes,
            revision: None,
        });
    }
    let issue = Issue {
        number: args.number.clone(),
        issued,
        authorised,
        replaces,
        allow_overdue: args.allow_overdue,
    };
    let method = Method {
        software: crate::pipeline::reanalyze::software(&capture),
        capture: crate::certificate::capture_settings(&capture),
    };
    let doc = certificate::build(
        &report,
        &assets,
        &issue,
        &method,
        &recordings,
        json.clone().into_bytes(),
    )
    .map_err(|e| Unusable::new("certificate", e))?;
    let (pdf, pages) = certificate::pdf::render(&doc);
    crate::outcome::interrupted().context("certificate stopped; nothing was written")?;
    if let Some(r) = &args.report_out {
        crate::datadir::write_atomic(r, json.as_bytes())
            .map_err(|e| Unusable::new(format!("--report-out {}", r.display()), e))?;
    }
    crate::datadir::write_atomic(&args.out, &pdf)
        .map_err(|e| Unusable::new(format!("--out {}", args.out.display()), e))?;
    crate::outln!(
        "wrote {}: certificate {} ({}), {} page{}, report SHA-256 {}",
        args.out.display(),
        doc.number,
        match &issue.authorised {
            Some(s) => format!("authorised by {}", s.name),
            None => "DRAFT, not authorised".to_string(),
        },
        pages,
        if pages == 1 { "" } else { "s" },
        doc.report_sha256
    )?;
    Ok(if doc.banners.iter().any(|b| b.starts_with("WARNING")) {
        Outcome::Warnings
    } else {
        Outcome::Ok
    })
}
