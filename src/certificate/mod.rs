//! Calibration certificates: what ISO/IEC 17025 7.8.2 and 7.8.4 ask of one, made
//! from a finished report of complete runs of one stage and the lab's asset register
//! ([`build`], a [`Document`]), and written as PDF (`pdf`).
//!
//! Every figure is the report's in its printed form (`report::tables`), so the
//! certificate and the report it rests on say the same to the last digit; the
//! certificate prints and embeds the SHA-256 of each recording and of the canonical
//! report JSON, which it also carries as an embedded file. A certificate is refused,
//! not written with a gap, when its runs are partial, name different stages, leave
//! an instrument unnamed or name one the register does not know, or used an
//! instrument past its due date (unless that is allowed, and then said on every
//! page).

mod metrics;
pub mod pdf;
pub mod verify;

use crate::assets::{Assets, Instrument, InstrumentKind, Used};
use crate::model::Role;
use crate::report::tables::{self, WorkspaceLine};
use crate::report::{Report, RunReport};
use chrono::NaiveDate;

/// Who authorised a certificate.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Signer {
    /// Their name.
    pub name: String,
    /// Their role (the authority to sign).
    pub role: String,
}

/// What the issuer decides: the number, the date of issue, who authorised it, what it
/// replaces.
#[derive(Debug, Clone)]
pub struct Issue {
    /// The certificate's unique number.
    pub number: String,
    /// The date of issue.
    pub issued: NaiveDate,
    /// Who authorised it (`None`: a draft, which says so on every page).
    pub authorised: Option<Signer>,
    /// The certificate this one corrects (7.8.8).
    pub replaces: Option<String>,
    /// Issue even though an instrument was past its due date on a run's day; every
    /// page says so.
    pub allow_overdue: bool,
}

/// A file the certificate rests on, by its hash.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hashed {
    /// As the report names it.
    pub name: String,
    /// SHA-256, lower-case hex.
    pub sha256: String,
    /// Its size.
    pub bytes: u64,
    /// The revision of its analysis in the daemon's store that the certificate rests
    /// on (`store::revisions`); `None` for one made from files, outside a store.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub revision: Option<u64>,
}

/// How the runs were measured and analysed.
#[derive(Debug, Clone)]
pub struct Method {
    /// The software and its version (`stagecal 0.1.0, analysis 0.1.0+…`).
    pub software: String,
    /// The capture settings, `name = value`.
    pub capture: Vec<(String, String)>,
}

/// The facts a certificate was made from besides its report and the register, as it
/// embeds them (`certificate.json`): with the recordings and the register they make
/// the same PDF again, byte for byte, which is how `stagecal verify` checks every
/// page.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Facts {
    /// `stagecal-certificate/1`.
    pub format: String,
    /// The number.
    pub number: String,
    /// The date of issue, YYYY-MM-DD.
    pub issued: String,
    /// Who authorised it.
    pub authorised: Option<Signer>,
    /// The certificate it corrects.
    pub replaces: Option<String>,
    /// Whether an overdue instrument was allowed.
    pub allow_overdue: bool,
    /// The software and its version.
    pub software: String,
    /// The capture settings, `name = value`.
    pub capture: Vec<(String, String)>,
    /// The recordings it rests on.
    pub recordings: Vec<Hashed>,
}

/// The capture settings as a certificate prints and embeds them, `name = value`.
pub fn capture_settings(capture: &crate::align::CaptureConfig) -> Vec<(String, String)> {
    match serde_json::to_value(capture) {
        Ok(serde_json::Value::Object(m)) => {
            m.into_iter().map(|(k, v)| (k, v.to_string())).collect()
        }
        _ => Vec::new(),
    }
}

/// The capture settings `facts` state, read as `[capture]` is: every key known, every
/// value a number in its range.
pub fn stated_capture(facts: &Facts) -> Result<crate::align::CaptureConfig, CertificateError> {
    let mut map = serde_json::Map::new();
    for (k, v) in &facts.capture {
        let value: serde_json::Value = serde_json::from_str(v)
            .map_err(|_| CertificateError::Refused(format!("capture {k} = {v}: not a number")))?;
        map.insert(k.clone(), value);
    }
    let c: crate::align::CaptureConfig = serde_json::from_value(serde_json::Value::Object(map))
        .map_err(|e| CertificateError::Refused(format!("capture: {e}")))?;
    c.validate()
        .map_err(|e| CertificateError::Refused(format!("capture: {e}")))?;
    Ok(c)
}

/// [`Facts::format`].
pub const FACTS_FORMAT: &str = "stagecal-certificate/1";

impl Facts {
    /// The issue, the method and the recordings these facts state, or why not.
    pub fn parts(&self) -> Result<(Issue, Method, Vec<Hashed>), CertificateError> {
        if self.format != FACTS_FORMAT {
            return refuse(format!(
                "certificate.json is {:?}, not {FACTS_FORMAT}",
                self.format
            ));
        }
        let issued = NaiveDate::parse_from_str(&self.issued, "%Y-%m-%d").map_err(|_| {
            CertificateError::Refused(format!(
                "certificate.json: issued {:?} is no date",
                self.issued
            ))
        })?;
        Ok((
            Issue {
                number: self.number.clone(),
                issued,
                authorised: self.authorised.clone(),
                replaces: self.replaces.clone(),
                allow_overdue: self.allow_overdue,
            },
            Method {
                software: self.software.clone(),
                capture: self.capture.clone(),
            },
            self.recordings.clone(),
        ))
    }
}

/// One block of a certificate's text.
#[derive(Debug, Clone, PartialEq)]
pub enum Block {
    /// The title.
    Title(String),
    /// A section's heading.
    Heading(String),
    /// A paragraph.
    Para(String),
    /// A label and its value.
    Field(String, String),
    /// A table: column widths (pt), which columns are figures (right-aligned), the
    /// header, the rows.
    Table {
        /// The width of each column, pt.
        widths: Vec<f32>,
        /// Whether each column holds figures, set right-aligned.
        figures: Vec<bool>,
        /// The header cells.
        header: Vec<String>,
        /// The rows' cells.
        rows: Vec<Vec<String>>,
    },
}

/// A certificate, ready to be laid out.
#[derive(Debug, Clone)]
pub struct Document {
    /// Its number (on every page).
    pub number: String,
    /// Lines under every page's header: DRAFT, SIMULATED, overdue instruments.
    pub banners: Vec<String>,
    /// The text.
    pub blocks: Vec<Block>,
    /// The canonical report JSON, embedded.
    pub report_json: Vec<u8>,
    /// The [`Facts`] as JSON, embedded.
    pub facts_json: Vec<u8>,
    /// Its SHA-256.
    pub report_sha256: String,
    /// The recordings' SHA-256, in report order.
    pub recording_sha256: Vec<String>,
    /// The PDF's `/Producer`.
    pub producer: String,
    /// The PDF's `/Subject`.
    pub subject: String,
    /// The PDF's `/Keywords`: the hashes, for a reader that shows only those.
    pub keywords: String,
    /// The PDF's file identifier: the first 16 bytes of the report's SHA-256 and the
    /// number's, so that two certificates differ in it and one made twice does not.
    pub file_id: [u8; 16],
}

/// Why a certificate was not made.
#[derive(Debug, thiserror::Error)]
pub enum CertificateError {
    /// What is missing or wrong in the runs or the register, for people.
    #[error("no certificate: {0}")]
    Refused(String),
    /// What is wrong in one fact the issuer gave (`number`, `replaces`, `issued`,
    /// `allow_overdue`), named so that an API answer can say which.
    #[error("no certificate: {message}")]
    Issue {
        /// The fact, as the API's request names it.
        field: &'static str,
        /// What is wrong, for people.
        message: String,
    },
}

impl CertificateError {
    /// The request field at fault: the issuer's fact, else the recordings.
    pub fn field(&self) -> &'static str {
        match self {
            CertificateError::Refused(_) => "recordings",
            CertificateError::Issue { field, .. } => field,
        }
    }
}

fn refuse<T>(why: impl Into<String>) -> Result<T, CertificateError> {
    Err(CertificateError::Refused(why.into()))
}

fn refuse_fact<T>(field: &'static str, why: impl Into<String>) -> Result<T, CertificateError> {
    Err(CertificateError::Issue {
        field,
        message: why.into(),
    })
}

/// The one stage every run names, from the register.
fn item<'a>(
    report: &Report,
    assets: &'a Assets,
) -> Result<&'a crate::assets::StageAsset, CertificateError> {
    let mut ids: Vec<&str> = Vec::new();
    for run in &report.runs {
        match run.identity.as_ref().and_then(|i| i.stage_id.as_deref()) {
            Some(id) => {
                if !ids.contains(&id) {
                    ids.push(id)
                }
            }
            None => {
                return refuse(format!(
                    "{}: its session header names no stage (session.stage.id)",
                    run.recording
                ))
            }
        }
    }
    match ids.as_slice() {
        [] => refuse("no run to certify"),
        [one] => assets.stage(one).ok_or_else(|| {
            CertificateError::Refused(format!(
                "stage {one:?} is not in the asset register (no [[stage]] with that id)"
            ))
        }),
        many => refuse(format!(
            "the runs name {} stages ({}): a certificate is for one item",
            many.len(),
            many.join(", ")
        )),
    }
}

/// The instruments of one run, each from the register: the DAQ, then a sensor per
/// measured role the run has.
fn instruments<'a>(
    run: &RunReport,
    assets: &'a Assets,
) -> Result<Vec<(String, &'a Instrument)>, CertificateError> {
    let used = run.used();
    let Some(id) = &run.identity else {
        return refuse(format!(
            "{}: it states no identity (an old stored run)",
            run.recording
        ));
    };
    let mut out = Vec::new();
    let daq = used.daq.as_deref().ok_or_else(|| {
        CertificateError::Refused(format!(
            "{}: its session header names no DAQ serial (session.daq.serial)",
            run.recording
        ))
    })?;
    out.push(("DAQ".to_string(), daq));
    for c in id
        .sensors
        .iter()
        .filter(|c| Role::MEASURED.contains(&c.role))
    {
        match &c.sensor_serial {
            Some(s) => out.push((format!("{} sensor (ai{})", c.role, c.channel), s.as_str())),
            None => {
                return refuse(format!(
                    "{}: its session header names no serial for the {} sensor (session.channels[].sensor_serial of ai{}): a certificate's traceability needs every instrument named",
                    run.recording, c.role, c.channel
                ))
            }
        }
    }
    assets
        .check_known(&Used {
            stage: None,
            ..used.clone()
        })
        .map_err(|e| CertificateError::Refused(format!("{}: {e}", run.recording)))?;
    Ok(out
        .into_iter()
        .filter_map(|(what, s)| assets.instrument(s).map(|i| (what, i)))
        .collect())
}

/// A certificate number: 1 to 64 of A-Z, a-z, 0-9, '.', '_', '/', '-'.
/// 1 to 64 characters in `/`-separated parts, each of A-Z, a-z, 0-9, `.`, `_`, `-`,
/// beginning and ending with a letter or digit: no empty part, no `.` or `..`, nothing
/// a reader or a path could take for something else.
fn number_shaped(n: &str) -> bool {
    let part = |p: &str| {
        let b = p.as_bytes();
        !b.is_empty()
            && b[0].is_ascii_alphanumeric()
            && b[b.len() - 1].is_ascii_alphanumeric()
            && b.iter()
                .all(|c| c.is_ascii_alphanumeric() || b"._-".contains(c))
    };
    n.len() <= 64 && n.split('/').all(part)
}

/// Every text the certificate prints that comes from the register, the issuer or a
/// file name can be set in its font (WinAnsiEncoding: Latin-1 and a few more), so
/// that no name is printed as `?`.
fn printable(
    assets: &Assets,
    stage: &crate::assets::StageAsset,
    issue: &Issue,
    recordings: &[Hashed],
    traceability: &[(String, &Instrument)],
) -> Result<(), CertificateError> {
    let mut texts: Vec<(String, &str)> = vec![
        ("lab.name".into(), &assets.lab.name),
        ("lab.address".into(), &assets.lab.address),
        ("stage.model".into(), &stage.model),
        ("stage.serial".into(), &stage.serial),
        ("stage.owner".into(), &stage.owner),
        ("stage.id".into(), &stage.id),
    ];
    texts.extend(
        assets
            .lab
            .accreditation
            .as_deref()
            .map(|a| ("lab.accreditation".into(), a)),
    );
    texts.extend(
        stage
            .owner_contact
            .as_deref()
            .map(|c| ("stage.owner_contact".into(), c)),
    );
    if let Some(s) = &issue.authorised {
        texts.push(("the signer's name".into(), &s.name));
        texts.push(("the signer's role".into(), &s.role));
    }
    for (_, i) in traceability {
        texts.push((format!("instrument {} model", i.serial), &i.model));
        texts.push((format!("instrument {} serial", i.serial), &i.serial));
        texts.push((
            format!("instrument {} certificate.number", i.serial),
            &i.certificate.number,
        ));
        texts.push((
            format!("instrument {} certificate.lab", i.serial),
            &i.certificate.lab,
        ));
    }
    for r in recordings {
        texts.push(("a recording's name".into(), &r.name));
    }
    match texts.iter().find(|(_, t)| !pdf::printable(t)) {
        Some((what, t)) => {
            let why = format!(
                "{what} {t:?} has characters the certificate's font cannot print (Latin-1 and a few more): write it in Latin letters"
            );
            match what.as_str() {
                "the signer's role" => refuse_fact("signer_role", why),
                "the signer's name" => refuse_fact("signer", why),
                _ => refuse(why),
            }
        }
        None => Ok(()),
    }
}

/// The certificate of `report` (finished with `assets`, so that its budgets are the
/// certificates' figures), resting on `recordings` and on `report_json`.
pub fn build(
    report: &Report,
    assets: &Assets,
    issue: &Issue,
    method: &Method,
    recordings: &[Hashed],
    report_json: Vec<u8>,
) -> Result<Document, CertificateError> {
    let number = issue.number.as_str();
    if !number_shaped(number) {
        return refuse_fact(
            "number",
            format!("certificate number {number:?}: 1 to 64 of A-Z, a-z, 0-9, '.', '_', '-' in parts separated by '/', each beginning and ending with a letter or a digit"),
        );
    }
    let stage = item(report, assets)?;
    let mut banners = Vec::new();
    if issue.authorised.is_none() {
        banners.push("DRAFT: not authorised; not valid as a calibration certificate".to_string());
    }
    if report
        .runs
        .iter()
        .any(|r| r.identity.as_ref().is_some_and(|i| i.is_simulated()))
    {
        banners.push(format!(
            "{}: this document is not a calibration certificate",
            crate::report::SIMULATED_TITLE
        ));
    }
    let mut days = Vec::new();
    let mut traceability: Vec<(String, &Instrument)> = Vec::new();
    for run in &report.runs {
        if !run.coverage.as_ref().is_some_and(|c| c.complete) {
            return refuse(format!(
                "{} is a partial run ({}): a certificate rests on complete runs only",
                run.recording,
                run.coverage
                    .as_ref()
                    .map_or("its coverage is unknown".to_string(), |c| c.describe())
            ));
        }
        if !run
            .uncertainty
            .as_ref()
            .is_some_and(|u| u.inputs.instruments.starts_with("certificates "))
        {
            return refuse(format!(
                "{}: its budget does not use the instruments' certificates",
                run.recording
            ));
        }
        let (day, end) = run.day().zip(run.end_day()).ok_or_else(|| {
            CertificateError::Refused(format!("{}: its start time is not a date", run.recording))
        })?;
        days.extend([day, end]);
        let named = instruments(run, assets)?;
        for (k, (what, i)) in named.iter().enumerate() {
            if named[..k].iter().any(|(_, o)| o.serial == i.serial) {
                return refuse(format!(
                    "{}: instrument {} is named for two channels; one sensor measures one channel",
                    run.recording, i.serial
                ));
            }
            if day < i.certificate.date {
                return refuse(format!(
                    "instrument {} ({what}) was calibrated on {}, after {} was made on {day}: its certificate is not the one the run was made under",
                    i.serial, i.certificate.date, run.recording
                ));
            }
        }
        for (what, i) in named {
            if end > i.certificate.due {
                let o = format!(
                    "instrument {} ({}) was past its calibration due date {} on {end}, a day of {}",
                    i.serial, what, i.certificate.due, run.recording
                );
                if !issue.allow_overdue {
                    return refuse_fact(
                        "allow_overdue",
                        format!("{o} (an overdue instrument is allowed only when asked for)"),
                    );
                }
                banners.push(format!("WARNING: {o}"));
            }
            if !traceability.iter().any(|(_, t)| t.serial == i.serial) {
                traceability.push((what, i));
            }
        }
    }
    for (k, run) in report.runs.iter().enumerate() {
        if let Some(other) = report.runs[..k]
            .iter()
            .find(|o| o.session_id == run.session_id)
        {
            return refuse(format!(
                "{} and {} are the same session {}: a run counts once",
                other.recording, run.recording, run.session_id
            ));
        }
    }
    for (k, r) in recordings.iter().enumerate() {
        if r.name.is_empty() || r.name.contains('/') || r.name == ".." || r.name == "." {
            return refuse(format!(
                "{:?}: a certificate names its recordings by their file names",
                r.name
            ));
        }
        if recordings[..k].iter().any(|o| o.name == r.name) {
            return refuse(format!("two recordings named {}", r.name));
        }
        if let Some(other) = recordings[..k].iter().find(|o| o.sha256 == r.sha256) {
            return refuse(format!(
                "{} and {} are the same bytes (SHA-256 {}): a run counts once",
                other.name, r.name, r.sha256
            ));
        }
    }
    if let Some(r) = &issue.replaces {
        if r == number || !number_shaped(r) {
            return refuse_fact("replaces", format!(
                "replaces {r:?}: the number of another certificate (1 to 64 of A-Z, a-z, 0-9, '.', '_', '/', '-')"
            ));
        }
    }
    printable(assets, stage, issue, recordings, &traceability)?;
    days.sort();
    days.dedup();
    let (first, last) = (days[0], days[days.len() - 1]);
    if issue.issued < last {
        return refuse_fact(
            "issued",
            format!(
                "the date of issue {} is before the last date of calibration {last}",
                issue.issued
            ),
        );
    }
    let calibrated = if first == last {
        first.to_string()
    } else {
        format!("{first} to {last}")
    };
    let report_sha256 = hex(&sha256(&report_json));
    let mut blocks = vec![
        Block::Title("Calibration certificate".into()),
        Block::Field("Certificate number".into(), number.to_string()),
    ];
    if let Some(r) = &issue.replaces {
        blocks.push(Block::Field(
            "Replaces".into(),
            format!("certificate {r}, which this certificate corrects and supersedes"),
        ));
    }
    blocks.extend([
        Block::Heading("Laboratory".into()),
        Block::Field("Name".into(), assets.lab.name.clone()),
        Block::Field("Address".into(), assets.lab.address.clone()),
    ]);
    if let Some(a) = &assets.lab.accreditation {
        blocks.push(Block::Field("Accreditation".into(), a.clone()));
    }
    blocks.extend([
        Block::Heading("Customer and item calibrated".into()),
        Block::Field("Customer".into(), stage.owner.clone()),
    ]);
    if let Some(c) = &stage.owner_contact {
        blocks.push(Block::Field("Contact".into(), c.clone()));
    }
    blocks.extend([
        Block::Field("Item".into(), stage.model.clone()),
        Block::Field("Serial number".into(), stage.serial.clone()),
        Block::Field("Asset id".into(), stage.id.clone()),
        Block::Field("Date of calibration".into(), calibrated),
        Block::Field("Date of issue".into(), issue.issued.to_string()),
        Block::Heading("Method".into()),
        Block::Para(
            "The stage's input screw is turned through a program of targets while eddy-current sensors measure the input and the platform; after each command the output is averaged over a capture window once it has settled, and the results are computed from those points (least-squares ratio, strokes, positioning deviations, ISO 230-2 where the run has both directions and several cycles). The uncertainty is evaluated as the Guide to the expression of uncertainty in measurement (GUM) describes."
                .into(),
        ),
        Block::Field("Software".into(), method.software.clone()),
        Block::Field(
            "Capture settings".into(),
            method
                .capture
                .iter()
                .map(|(k, v)| format!("{k} = {v}"))
                .collect::<Vec<_>>()
                .join(", "),
        ),
    ]);
    for run in &report.runs {
        let program = run
            .coverage
            .as_ref()
            .and_then(|c| c.planned.as_ref())
            .map_or_else(
                || format!("{} points", run.points.len()),
                |p| {
                    format!(
                        "{} commands from {} to {} µm of input, {} points",
                        p.commands,
                        crate::report::num(Some(p.input_from_um), 1),
                        crate::report::num(Some(p.input_to_um), 1),
                        run.points.len()
                    )
                },
            );
        blocks.push(Block::Field(
            format!("Program, {} axis", run.axis),
            format!("session {}: {program}", run.session_id),
        ));
    }
    blocks.push(Block::Heading("Results".into()));
    blocks.push(Block::Para(
        "Each result is given as value ± U, the expanded uncertainty: the combined standard uncertainty multiplied by the coverage factor k for a coverage probability of approximately 95 % (k from the effective degrees of freedom, Welch–Satterthwaite). The positioning deviations further below are descriptive statistics of the measured deviations, without an uncertainty of their own."
            .into(),
    ));
    for run in &report.runs {
        results(&mut blocks, run);
    }
    if let WorkspaceLine::Computed { workspace: w, .. } = tables::workspace_line(report) {
        blocks.push(Block::Field(
            "Workspace (maximum inscribed rectangle)".into(),
            spelled(&tables::workspace_figure(report, w, "x", "um", "um^2")),
        ));
    }
    for run in &report.runs {
        deviations(&mut blocks, run);
    }
    blocks.extend([
        Block::Heading("Environmental conditions".into()),
        Block::Para(
            "Not recorded: the sessions carry no temperature or humidity channel. The budget's drift term bounds the thermal drift of the sensors over each run."
                .into(),
        ),
        Block::Heading("Metrological traceability".into()),
        Block::Para(
            "The measuring instruments, each calibrated by the laboratory named on its own certificate; their certificates' figures are the ones the uncertainty budgets use."
                .into(),
        ),
        Block::Table {
            widths: vec![110.0, 82.0, 90.0, 88.0, 56.0, 56.0],
            figures: vec![false; 6],
            header: ["Instrument", "Serial", "Certificate", "Issued by", "Date", "Due"]
                .map(String::from)
                .to_vec(),
            rows: traceability
                .iter()
                .map(|(what, i)| {
                    vec![
                        format!(
                            "{} {}",
                            match i.kind {
                                InstrumentKind::Usb4432 => "DAQ".to_string(),
                                InstrumentKind::Ecl202 => what.clone(),
                            },
                            i.model
                        ),
                        i.serial.clone(),
                        i.certificate.number.clone(),
                        i.certificate.lab.clone(),
                        i.certificate.date.to_string(),
                        i.certificate.due.to_string(),
                    ]
                })
                .collect(),
        },
        Block::Heading("Statement".into()),
        Block::Para("The results relate only to the item calibrated.".into()),
        Block::Heading("Records".into()),
        Block::Para(
            "This certificate rests on the recordings and the report below, identified by their SHA-256. The report (report v1 JSON) is embedded in this file as report.json; `stagecal replay` of the recordings with the same asset register and settings gives it again."
                .into(),
        ),
    ]);
    // Full width: a SHA-256 in Helvetica is up to 356 pt, wider than a field's value.
    for (i, r) in recordings.iter().enumerate() {
        let revision = r
            .revision
            .map(|n| format!(", analysis revision {n} of the station's store"))
            .unwrap_or_default();
        blocks.push(Block::Para(format!(
            "Recording {} ({}, {} bytes{revision}): SHA-256 {}",
            i + 1,
            r.name,
            r.bytes,
            r.sha256
        )));
    }
    blocks.push(Block::Para(format!(
        "Report (report.json, {} bytes): SHA-256 {report_sha256}",
        report_json.len()
    )));
    blocks.push(Block::Heading("Authorisation".into()));
    match &issue.authorised {
        Some(s) => blocks.push(Block::Field(
            "Authorised by".into(),
            format!("{}, {}, on {}", s.name, s.role, issue.issued),
        )),
        None => blocks.push(Block::Para(
            "Not authorised: this is a draft. A certificate is issued once a person with the authority to sign it has authorised it."
                .into(),
        )),
    }
    let mut id = [0u8; 16];
    let digest = sha256(format!("{report_sha256} {number}").as_bytes());
    id.copy_from_slice(&digest[..16]);
    let recording_sha256: Vec<String> = recordings.iter().map(|r| r.sha256.clone()).collect();
    Ok(Document {
        number: number.to_string(),
        banners,
        blocks,
        keywords: format!(
            "report sha256 {report_sha256}; recordings sha256 {}",
            recording_sha256.join(" ")
        ),
        subject: format!(
            "{} serial {}, calibrated {}",
            stage.model, stage.serial, days[0]
        ),
        producer: method.software.clone(),
        facts_json: facts_json(number, issue, method, recordings),
        report_json,
        report_sha256,
        recording_sha256,
        file_id: id,
    })
}

/// The facts of a certificate as it embeds them.
fn facts_json(number: &str, issue: &Issue, method: &Method, recordings: &[Hashed]) -> Vec<u8> {
    let facts = Facts {
        format: FACTS_FORMAT.into(),
        number: number.to_string(),
        issued: issue.issued.to_string(),
        authorised: issue.authorised.clone(),
        replaces: issue.replaces.clone(),
        allow_overdue: issue.allow_overdue,
        software: method.software.clone(),
        capture: method.capture.clone(),
        recordings: recordings.to_vec(),
    };
    // Plain strings, numbers and lists: serialising cannot fail.
    let mut out = serde_json::to_vec_pretty(&facts).unwrap_or_default();
    out.push(b'\n');
    out
}

/// Text for people: `um` as `µm`, as the report writes it for a terminal.
fn spelled(text: &str) -> String {
    crate::outcome::spelled(text, crate::outcome::Charset::Unicode)
}

/// A run's results with their uncertainties, in the report's printed form.
fn results(blocks: &mut Vec<Block>, run: &RunReport) {
    let q = tables::quantities(run);
    blocks.push(Block::Para(format!(
        "{} axis, session {} ({}):",
        run.axis, run.session_id, run.recording
    )));
    let mut field =
        |label: &str, value: String| blocks.push(Block::Field(label.into(), spelled(&value)));
    field(
        "Reduction ratio (least squares)",
        tables::headline(&q.ratio, "", q.ratio_u.as_ref()),
    );
    field(
        "Input stroke",
        tables::headline(&q.stroke_input_um, "um", q.stroke_input_u.as_ref()),
    );
    field(
        "Output stroke",
        tables::headline(&q.stroke_output_um, "um", q.stroke_output_u.as_ref()),
    );
    if let Some(res) = &q.resolution {
        field(
            "Resolution",
            format!(
                "{} um output per {} um input step ({}; informative, no uncertainty of its own)",
                res.output_step_um,
                res.input_step_um,
                if res.detectable {
                    "detectable at the 95 % level"
                } else {
                    "NOT detectable at the 95 % level"
                }
            ),
        );
    }
}

/// A run's Tables 1–2 and ISO 230-2 figures, in the report's printed form.
fn deviations(blocks: &mut Vec<Block>, run: &RunReport) {
    let (label, what) = crate::report::run_title(run);
    blocks.push(Block::Heading(spelled(&format!(
        "{label}: {what}, {} axis (µm)",
        run.axis
    ))));
    for t in crate::report::error_subtables(run) {
        blocks.push(Block::Table {
            widths: vec![60.0, 120.0, 140.0, 120.0],
            figures: vec![false, true, true, true],
            header: std::iter::once("Axis".to_string())
                .chain(t.headers.iter().map(|h| format!("{h} (µm)")))
                .collect(),
            rows: t
                .rows
                .iter()
                .map(|(role, v)| {
                    std::iter::once(role.to_string())
                        .chain(v.iter().cloned())
                        .collect()
                })
                .collect(),
        });
    }
    let iso = crate::report::iso::text(run);
    if !iso.trim().is_empty() {
        blocks.push(Block::Para(spelled(iso.trim_end())));
    }
}

fn sha256(bytes: &[u8]) -> [u8; 32] {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).into()
}

pub use crate::datadir::inputs::hex;

#[cfg(test)]
mod tests {
    use super::number_shaped;

    /// deploy/openapi.json's pattern of a certificate number says the same.
    #[test]
    fn a_number_is_parts_of_letters_and_digits_between_slashes() {
        for good in [
            "CAL-1",
            "C/1",
            "CAL-2026-0042",
            "a.b_c-d/E9",
            "1",
            &"9".repeat(64),
        ] {
            assert!(number_shaped(good), "{good:?}");
        }
        for bad in [
            "",
            "/",
            ".",
            "..",
            "CAL-1/",
            "/CAL-1",
            "CAL//1",
            "a/../CAL-1",
            "a/./b",
            "-1",
            "1-",
            "a b",
            "CAL_1.",
            "é",
            &"9".repeat(65),
        ] {
            assert!(!number_shaped(bad), "{bad:?}");
        }
    }
}
