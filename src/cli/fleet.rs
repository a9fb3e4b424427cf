//! `stagecal fleet`: reads the central store and writes the fleet view (`fleet`).

use crate::fleet::page;
use crate::outcome::{Outcome, Unusable};
use crate::store::central::Central;
use crate::store::forward::CONNECT_LIMIT;
use crate::store::StoreConfig;
use clap::Args;
use std::path::PathBuf;

/// `stagecal fleet` arguments.
#[derive(Debug, Args)]
pub struct FleetArgs {
    /// The central store: postgres://USER@HOST[:PORT]/DB (password from the URL or
    /// PGPASSWORD).
    #[arg(long)]
    pub store: String,
    /// Only runs that started in the last N days (`30d` or `30`; default: all).
    #[arg(long, value_parser = days, value_name = "DAYS")]
    pub since: Option<f64>,
    /// A station whose latest complete run is older than this is overdue, days.
    #[arg(long, default_value = "7", value_parser = days, value_name = "DAYS")]
    pub overdue_days: f64,
    /// The output directory (created when missing; its fleet files are replaced).
    #[arg(long)]
    pub out: PathBuf,
}

/// A number of days, `30` or `30d`: finite, above 0, at most 100 years.
fn days(s: &str) -> Result<f64, String> {
    let n = s.strip_suffix('d').unwrap_or(s);
    match n.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 36_525.0 => Ok(v),
        _ => Err(format!(
            "{s:?} is not a number of days above 0 and at most 36525 (like 30 or 30d)"
        )),
    }
}

/// Runs the command: exit 2 for a store it cannot use, 3 when a stored run could not
/// be read (named on stderr, the view made of the others).
pub fn run(a: &FleetArgs) -> anyhow::Result<Outcome> {
    let target = StoreConfig {
        url: Some(a.store.clone()),
    }
    .target()
    .map_err(|e| Unusable::new("--store", e))?;
    let crate::store::StoreTarget::Postgres(url) = target else {
        return Err(Unusable::new(
            "--store",
            "the fleet view reads a central store: give postgres://USER@HOST[:PORT]/DB",
        )
        .into());
    };
    let now = crate::clock::now_ns();
    let since_ns = a.since.map(|d| now.saturating_sub((d * 86_400e9) as u64));
    // Nothing is written unless all three files can be: the directory is one (or can be
    // made), and each file is absent or a regular file.
    let names = ["fleet.json", "fleet.csv", "index.html"];
    let refused = |why: String| Unusable::new(format!("--out {}", a.out.display()), why);
    match std::fs::symlink_metadata(&a.out) {
        Ok(m) if !m.is_dir() => return Err(refused("not a directory".into()).into()),
        _ => {}
    }
    for n in names {
        if let Ok(m) = std::fs::symlink_metadata(a.out.join(n)) {
            if !m.is_file() {
                return Err(refused(format!("{n} there is not a regular file")).into());
            }
        }
    }
    let mut central = Central::connect_within(&url, CONNECT_LIMIT, true)
        .map_err(|e| Unusable::new("--store", e))?;
    // Every station's runs: the window is applied by `fleet::build`, which still lists a
    // station whose latest complete run is older than it as overdue.
    // Each run read into its small view as it arrives, never every run's JSON at once.
    let mut gathered = crate::fleet::Gather::default();
    central
        .each_latest_run(None, &mut |st, rec, rev, started, json| {
            gathered.add(&st, &rec, rev, started, json)
        })
        .map_err(|e| Unusable::new("--store", e))?;
    let fleet = gathered.finish(since_ns, now, a.overdue_days);
    crate::datadir::create_shared_dir(&a.out).map_err(|e| refused(e.to_string()))?;
    let texts = [page::json(&fleet), page::csv(&fleet), page::html(&fleet)];
    for (name, text) in names.iter().zip(texts) {
        let path = a.out.join(name);
        crate::datadir::write_atomic(&path, text.as_bytes())
            .map_err(|e| anyhow::anyhow!(e).context(format!("writing {}", path.display())))?;
    }
    crate::outln!(
        "stagecal fleet: {} station(s), {} run(s), {} overdue, {} comparison(s): {}",
        fleet.stations.len(),
        fleet.runs,
        fleet.overdue.len(),
        fleet.comparisons.len(),
        a.out.join("index.html").display()
    )?;
    for p in &fleet.problems {
        crate::outcome::warn(&format!("warning: {p}"));
    }
    Ok(if fleet.problems.is_empty() {
        Outcome::Ok
    } else {
        Outcome::Warnings
    })
}

#[cfg(test)]
mod tests {
    use super::days;

    #[test]
    fn days_are_a_number_with_an_optional_d() {
        assert_eq!(days("30"), Ok(30.0));
        assert_eq!(days("30d"), Ok(30.0));
        assert_eq!(days("0.5d"), Ok(0.5));
        for bad in ["0", "-1", "inf", "NaN", "d", "", "40000", "3w"] {
            assert!(days(bad).is_err(), "{bad}");
        }
    }
}
