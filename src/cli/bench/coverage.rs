//! `stagecal bench coverage`: how often the regression's 95 % CI and the GUM expanded
//! interval of the reduction ratio contain the twin's true ratio
//! (`Simulation::truth().parameters.model.ratio`), over N runs with seeds 1..=N, each
//! simulated and aligned in this process (no file), first as the shipped twin (no
//! instrument errors), then with the twin's instrument errors drawn per run from
//! the figures of `deploy/instruments.toml` (the same figures the budget uses), so
//! the budget's type B part is exercised. Each proportion is printed with its
//! binomial standard error `sqrt(p(1 − p)/N)`. Nothing is asserted.

use crate::align::CaptureConfig;
use crate::analysis::instruments::{default_instruments, Instruments};
use crate::run::RunCore;
use crate::source::sim::instruments::InstrumentErrors;
use crate::source::sim::{SimConfig, Simulation};
use anyhow::Context;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// The twin's `[instruments]` from the budget's figures.
pub fn twin_errors(i: &Instruments) -> InstrumentErrors {
    InstrumentErrors {
        enabled: true,
        sensitivity_tolerance: i.ecl202.sensitivity_tolerance,
        linearity_fs: i.ecl202.linearity_fs,
        gain_accuracy: i.usb4432.gain_accuracy,
        offset_accuracy_v: i.usb4432.offset_accuracy_v,
        max_angle_deg: i.alignment.max_angle_deg,
    }
}

/// One run's outcome: did each interval contain the truth, and their half-widths.
#[derive(Debug, Clone, Copy, Default)]
struct Outcome {
    ci_covers: bool,
    u_covers: bool,
    ci_half: f64,
    u_half: f64,
}

/// Simulates one run and checks its intervals against the twin's ratio.
fn one(config: SimConfig) -> anyhow::Result<Outcome> {
    let sim = Simulation::new(config)?;
    let truth = sim.truth().parameters.model.ratio;
    let mut core = RunCore::new("coverage", &CaptureConfig::default());
    for frame in sim {
        core.push(&frame);
    }
    let run = core.into_report()?;
    let ci = run.stats.ratio.slope_ci95.context("no ratio CI")?;
    let u = run
        .uncertainty
        .as_ref()
        .and_then(|u| u.ratio.as_ref())
        .context("no ratio budget")?
        .interval;
    Ok(Outcome {
        ci_covers: ci[0] <= truth && truth <= ci[1],
        u_covers: u[0] <= truth && truth <= u[1],
        ci_half: (ci[1] - ci[0]) / 2.0,
        u_half: (u[1] - u[0]) / 2.0,
    })
}

/// Runs seeds 1..=n of `base` on the available cores.
fn many(base: &SimConfig, n: u64) -> anyhow::Result<Vec<Outcome>> {
    let threads = std::thread::available_parallelism().map_or(1, |t| t.get()) as u64;
    let next = AtomicU64::new(1);
    let results = std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads.min(n).max(1))
            .map(|_| {
                s.spawn(|| {
                    let mut out = Vec::new();
                    loop {
                        let seed = next.fetch_add(1, Ordering::Relaxed);
                        if seed > n {
                            return Ok::<_, anyhow::Error>(out);
                        }
                        let mut c = base.clone();
                        c.seed = seed;
                        out.push(one(c).with_context(|| format!("seed {seed}"))?);
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|w| w.join().expect("a coverage worker panicked"))
            .collect::<anyhow::Result<Vec<_>>>()
    })?;
    Ok(results.into_iter().flatten().collect())
}

/// `k/N = p ± sqrt(p(1 − p)/N)`.
fn proportion(k: usize, n: usize) -> String {
    let p = k as f64 / n as f64;
    format!(
        "{k}/{n} = {p:.3} ± {:.3}",
        (p * (1.0 - p) / n as f64).sqrt()
    )
}

/// `stagecal bench coverage`.
pub fn run(runs: u64, preset: &str, sample_rate_hz: f64) -> anyhow::Result<()> {
    if runs == 0 {
        return Err(crate::outcome::Unusable::new(
            "--runs 0".to_string(),
            std::io::Error::other("must be at least 1"),
        )
        .into());
    }
    let mut base = SimConfig::preset(preset)?;
    base.daq.sample_rate_hz = sample_rate_hz;
    base.validate()?;
    let truth = base.stage.axis(base.program.axis).ratio;
    crate::outln!(
        "bench coverage: preset {preset}, {sample_rate_hz} S/s, {runs} runs (seeds 1..{runs}), true ratio {truth}"
    )?;
    let inst = default_instruments();
    for (label, errors) in [
        (
            "instrument errors off (shipped twin)",
            InstrumentErrors::default(),
        ),
        (
            "instrument errors on (drawn per run from deploy/instruments.toml)",
            twin_errors(&inst),
        ),
    ] {
        let mut c = base.clone();
        c.instruments = errors;
        let t0 = Instant::now();
        let out = many(&c, runs)?;
        let n = out.len();
        let ci = out.iter().filter(|o| o.ci_covers).count();
        let u = out.iter().filter(|o| o.u_covers).count();
        let mean = |f: fn(&Outcome) -> f64| out.iter().map(f).sum::<f64>() / n as f64;
        crate::outln!("  {label}:")?;
        crate::outln!(
            "    regression 95 % CI contains the true ratio: {} (mean half-width {:.3e})",
            proportion(ci, n),
            mean(|o| o.ci_half)
        )?;
        crate::outln!(
            "    GUM expanded interval (U = k u_c) contains it: {} (mean U {:.3e})",
            proportion(u, n),
            mean(|o| o.u_half)
        )?;
        crate::outln!("    {n} runs in {:.1} s wall", t0.elapsed().as_secs_f64())?;
    }
    Ok(())
}
