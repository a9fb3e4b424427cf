//! The written reports: the listing of the reports directory ([`list_reports`],
//! [`last_report_date`]) and the lookup of one report's file ([`report_file`]) that
//! refuses any name outside it.

use super::super::command::NightlyFile;
use super::super::period::parse_date;
use crate::datadir::inputs::{is_own_dir, is_own_regular};
use chrono::NaiveDate;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A report directory.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ReportEntry {
    /// Its date, `YYYY-MM-DD`.
    pub date: String,
    /// The report files in it (`index.html`, `report.md`, `report.json`,
    /// `points.csv`), in that order.
    pub files: Vec<String>,
}

/// The reports of `out_dir`: every `YYYY-MM-DD` directory holding at least one report
/// file, newest first. A missing or unreadable directory has none.
pub fn list_reports(out_dir: &Path) -> Vec<ReportEntry> {
    let Ok(entries) = std::fs::read_dir(out_dir) else {
        return Vec::new();
    };
    let mut out: Vec<ReportEntry> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_str()?.to_string();
            parse_date(&name).ok()?;
            let dir = e.path();
            // A night's directory and its files are the report's own: a symbolic link
            // (to anywhere) is no report of this directory.
            if !is_own_dir(&dir) {
                return None;
            }
            let files: Vec<String> = NightlyFile::ALL
                .iter()
                .map(|f| f.file_name())
                .filter(|f| is_own_regular(&dir.join(f)))
                .map(str::to_string)
                .collect();
            (!files.is_empty()).then_some(ReportEntry { date: name, files })
        })
        .collect();
    out.sort_by(|a, b| b.date.cmp(&a.date));
    out
}

/// The date of the newest report of `out_dir`.
pub fn last_report_date(out_dir: &Path) -> Option<NaiveDate> {
    list_reports(out_dir)
        .first()
        .and_then(|e| parse_date(&e.date).ok())
}

/// Why [`report_file`] has no file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReportFileError {
    /// The date is not `YYYY-MM-DD` (400).
    #[error("{0:?} is not a date YYYY-MM-DD")]
    BadDate(String),
    /// Not a report file name (404).
    #[error("{0:?} is not a report file (index.html, report.md, report.json, points.csv, compensation.csv)")]
    BadFile(String),
    /// No such report (404).
    #[error("no {file} for {date}")]
    NotFound {
        /// The date.
        date: String,
        /// The file.
        file: String,
    },
}

/// The path and media type of a report file: `file` of the report of `date`
/// (`None`: `report.json`). Only the four report files of a `YYYY-MM-DD` directory
/// can be named, so no path leaves `out_dir`.
pub fn report_file(
    out_dir: &Path,
    date: &str,
    file: Option<&str>,
) -> Result<(PathBuf, &'static str), ReportFileError> {
    let d = parse_date(date).map_err(|_| ReportFileError::BadDate(date.to_string()))?;
    let name = file.unwrap_or("report.json");
    let format = NightlyFile::from_file_name(name)
        .ok_or_else(|| ReportFileError::BadFile(name.to_string()))?;
    let night = out_dir.join(d.format("%Y-%m-%d").to_string());
    let path = night.join(format.file_name());
    if !is_own_dir(&night) || !is_own_regular(&path) {
        return Err(ReportFileError::NotFound {
            date: date.to_string(),
            file: name.to_string(),
        });
    }
    Ok((path, format.content_type()))
}
