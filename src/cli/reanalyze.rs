//! `stagecal reanalyze`: one shard of the archive analysed into the central store
//! (`pipeline::reanalyze`).

use crate::outcome::{Outcome, Unusable};
use crate::pipeline::reanalyze::{analysis_version, list, run as reanalyze, Shard};
use crate::store::central::Central;
use crate::store::forward::CONNECT_LIMIT;
use crate::store::{StoreConfig, StoreTarget};
use clap::Args;
use std::path::PathBuf;

/// `stagecal reanalyze` arguments.
#[derive(Debug, Args)]
pub struct ReanalyzeArgs {
    /// The archive holding <station>/<name>.mcap: a directory (or file:///PATH), or
    /// s3://BUCKET/PREFIX (endpoint and credentials from the AWS_* variables).
    #[arg(long)]
    pub archive: String,
    /// The central store: postgres://USER@HOST[:PORT]/DB (password from the URL or
    /// PGPASSWORD).
    #[arg(long)]
    pub store: String,
    /// This shard, I/N (0 <= I < N), or N with I from JOB_COMPLETION_INDEX (what a
    /// Kubernetes Indexed Job sets); default: the whole archive.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// A configuration file whose [capture] settings the analysis uses (default: the
    /// built-in ones); they are part of the analysis version.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// Runs the command: exit 2 for an archive, store, shard or config it cannot use; 3
/// when a recording could not be analysed or the archive holds something else (each
/// named on stderr); 0 otherwise. The summary line is on stdout.
pub fn run(a: &ReanalyzeArgs) -> anyhow::Result<Outcome> {
    let job = std::env::var("JOB_COMPLETION_INDEX").ok();
    let shard = match &a.shard {
        Some(s) => Shard::parse(s, job.as_deref()).map_err(|e| Unusable::new("--shard", e))?,
        None => Shard::ALL,
    };
    let capture = match &a.config {
        Some(p) => crate::config::Config::load(p)?.capture,
        None => Default::default(),
    };
    // An object store's archive: its recordings are copied here one at a time.
    let copies = tempfile::Builder::new()
        .prefix("stagecal-reanalyze-")
        .tempdir()
        .map_err(|e| Unusable::new("a temporary directory", e))?;
    let objects = a
        .archive
        .get(..5)
        .is_some_and(|s| s.eq_ignore_ascii_case("s3://"));
    let (recordings, problems, archive) = if objects {
        let at = |e| Unusable::new(format!("--archive {}", a.archive), e);
        let url = crate::archive::ArchiveUrl::parse(&a.archive).map_err(at)?;
        let archive = crate::archive::Archive::open(&url).map_err(at)?;
        let (r, p) =
            crate::pipeline::reanalyze::list_objects(&archive, copies.path()).map_err(at)?;
        (r, p, Some(archive))
    } else {
        let root = match crate::archive::ArchiveUrl::parse(&a.archive) {
            Ok(crate::archive::ArchiveUrl::File { root }) => root,
            _ => PathBuf::from(&a.archive),
        };
        let (r, p) =
            list(&root).map_err(|e| Unusable::new(format!("--archive {}", root.display()), e))?;
        (r, p, None)
    };
    let StoreTarget::Postgres(url) = (StoreConfig {
        url: Some(a.store.clone()),
    })
    .target()
    .map_err(|e| Unusable::new("--store", e))?
    else {
        return Err(Unusable::new(
            "--store",
            "re-analysis writes to a central store: give postgres://USER@HOST[:PORT]/DB",
        )
        .into());
    };
    let mut central = Central::connect_within(&url, CONNECT_LIMIT, false)
        .map_err(|e| Unusable::new("--store", e))?;
    let version = analysis_version(&capture);
    let mine = recordings.iter().filter(|r| shard.holds(&r.key())).count() as u64;
    #[allow(clippy::disallowed_methods)]
    let terminal = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let bar = if terminal {
        indicatif::ProgressBar::new(mine)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let started = std::time::Instant::now();
    let summary = reanalyze(
        &recordings,
        shard,
        &capture,
        &version,
        &mut central,
        archive.as_ref(),
        &crate::clock::now_ns,
        &|_| bar.inc(1),
    )
    .map_err(|e| Unusable::new("--store", e))?;
    bar.finish_and_clear();
    let secs = started.elapsed().as_secs_f64();
    crate::outln!(
        "stagecal reanalyze: shard {}/{}, analysis {version}: {} recording(s) of {} in the archive, {} analysed ({:.1} MB, {:.1} s recorded) and {} already done, in {secs:.1} s; {} failure(s)",
        shard.index,
        shard.count,
        summary.assigned,
        recordings.len(),
        summary.analysed,
        summary.bytes as f64 / 1e6,
        summary.recorded_s,
        summary.skipped,
        summary.failures.len()
    )?;
    for p in problems.iter().chain(&summary.failures) {
        crate::outcome::warn(&format!("warning: {p}"));
    }
    Ok(if problems.is_empty() && summary.failures.is_empty() {
        Outcome::Ok
    } else {
        Outcome::Warnings
    })
}
