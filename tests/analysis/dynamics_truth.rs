//! The ring-down estimator end to end against the twin's truth: simulate, align, fit
//! every captured point's transient, summarize, and compare with the mode the twin
//! was built with (`truth().parameters.model.natural_hz` / `.damping`).
//!
//! The sweep is cut to 8 targets (7 full moves of 50 µm input, each ending in a
//! 1.5 µm stick-slip release: ≈ 0.47 µm of output ring, ± the repeatability draw) to
//! keep the debug-profile test fast; every other model parameter is the preset's.
//! Run with `--nocapture` to see the recovered values and their errors.

use stagecal::align::{Aligner, CaptureConfig, Captured, Output};
use stagecal::analysis::{summarize_dynamics, Dynamics, RingdownFit};
use stagecal::model::Frame;
use stagecal::source::sim::{SimConfig, Simulation, Truth};
use std::time::Instant;

/// Frequency bound, relative.
const F_TOL: f64 = 0.01;
/// Damping bound, relative.
const ZETA_TOL: f64 = 0.10;
const SEEDS: [u64; 3] = [1, 2, 3];
const RATES: [f64; 6] = [2_048.0, 5_120.0, 10_240.0, 25_600.0, 51_200.0, 102_400.0];

/// A preset with a seed and a sample rate, its sweep cut to 8 targets.
fn config(preset: &str, seed: u64, rate: f64) -> SimConfig {
    let mut c = SimConfig::preset(preset).unwrap();
    c.seed = seed;
    c.daq.sample_rate_hz = rate;
    c.program.sweep.count = 8;
    c
}

/// Runs the twin through the aligner: the captured points and the truth.
fn run(c: SimConfig) -> (Vec<Captured>, Truth) {
    let sim = Simulation::new(c).unwrap();
    let truth = sim.truth().clone();
    let mut aligner: Option<Aligner> = None;
    let mut points = Vec::new();
    let take = |o: Vec<Output>, points: &mut Vec<Captured>| {
        points.extend(o.into_iter().filter_map(|x| match x {
            Output::Point(p) => Some(p),
            Output::Event(_) => None,
        }))
    };
    for frame in sim {
        match frame {
            Frame::Session { session, .. } => {
                aligner = Some(Aligner::new(session, CaptureConfig::default()))
            }
            Frame::Block {
                log_time, block, ..
            } => {
                let o = aligner.as_mut().unwrap().push_block(log_time, &block);
                take(o, &mut points);
            }
            Frame::Command { log_time, command } => {
                let o = aligner.as_mut().unwrap().push_command(log_time, command);
                take(o, &mut points);
            }
            _ => {}
        }
    }
    take(aligner.unwrap().finish(), &mut points);
    (points, truth)
}

/// Time from each fitted point's stick-slip release (the end of its move) to the start
/// of its capture window, s: where the ring starts in the `transient_s` buffer.
fn release_to_window_s(points: &[Captured], truth: &Truth) -> Vec<f64> {
    points
        .iter()
        .filter(|p| p.ringdown.is_some())
        .filter_map(|p| {
            let t = truth
                .points
                .iter()
                .find(|t| t.command_id == p.command.command_id)?;
            Some((p.window_start_ns as f64 - t.move_end_ns as f64) * 1e-9)
        })
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b) / b
}

/// Every seed and rate of one preset; panics with the whole table on a miss.
fn check(preset: &str) {
    let mut failures = Vec::new();
    for rate in RATES {
        for seed in SEEDS {
            let t0 = Instant::now();
            let (points, truth) = run(config(preset, seed, rate));
            let model = &truth.parameters.model;
            let (f_n, zeta) = (model.natural_hz, model.damping);
            let lead = release_to_window_s(&points, &truth);
            let lead_range = lead
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(*v), hi.max(*v))
                });
            let fits: Vec<RingdownFit> = points.iter().filter_map(|p| p.ringdown).collect();
            let d: Dynamics = summarize_dynamics(&fits);
            let line = match (d.natural_frequency_hz, d.damping_ratio) {
                (Some(f), Some(z)) => {
                    let (ef, ez) = (rel(f, f_n), rel(z, zeta));
                    let line = format!(
                        "{preset} fs {rate:>6} seed {seed}: {}/{} points fitted, f_n {f:.3} Hz ({:+.4} %, sd {:.2} Hz), ζ {z:.5} ({:+.2} %, sd {:.5}), release {:.3}–{:.3} s before the window [{:.1} s]",
                        d.transients,
                        points.len(),
                        100.0 * ef,
                        d.natural_frequency_sd_hz.unwrap_or(f64::NAN),
                        100.0 * ez,
                        d.damping_ratio_sd.unwrap_or(f64::NAN),
                        lead_range.0,
                        lead_range.1,
                        t0.elapsed().as_secs_f64(),
                    );
                    if ef.abs() > F_TOL || ez.abs() > ZETA_TOL || d.transients < 3 {
                        failures.push(line.clone());
                    }
                    line
                }
                _ => {
                    let line = format!(
                        "{preset} fs {rate} seed {seed}: no ring-down fitted in {} points",
                        points.len()
                    );
                    failures.push(line.clone());
                    line
                }
            };
            println!("{line}");
            for f in &fits {
                println!(
                    "    f_n {:.3} ζ {:.5} A {:.3} µm rms {:.4} µm n {}",
                    f.natural_frequency_hz,
                    f.damping_ratio,
                    f.amplitude_um,
                    f.residual_rms_um,
                    f.samples
                );
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn paper_x_ringdown_matches_the_twins_mode() {
    check("paper-x");
}

#[test]
fn paper_y_ringdown_matches_the_twins_mode() {
    check("paper-y");
}

#[test]
fn resolution_steps_report_no_ringdown() {
    // The preset's 21 targets 0.5 µm apart (not cut: that would widen the steps). A 0.5
    // µm step releases 0.05 µm of input: ≈ 0.016 µm of output ring (± a repeatability
    // draw of 0.033 µm SD) under 0.03 µm of noise, nothing significant to fit, so no fit
    // rather than a made-up number. The first two commands do ring, and must be right:
    // command 0 moves 100 µm from the session's zero (a 1.5 µm release), and at command
    // 1's release that move's repeatability draw (SD 0.33 µm) gives way to the small
    // step's, an output step of several tenths of a µm.
    for seed in SEEDS {
        let mut c = SimConfig::preset("paper-resolution-x").unwrap();
        c.seed = seed;
        let (points, truth) = run(c);
        let model = &truth.parameters.model;
        assert!(points.len() >= 20, "seed {seed}: {} points", points.len());
        for p in &points {
            let id = p.command.command_id;
            match p.ringdown {
                Some(fit) if id >= 2 => {
                    panic!("seed {seed}, command {id}: a 0.5 µm step gave {fit:?}")
                }
                Some(fit) => {
                    println!("resolution seed {seed} command {id}: {fit:?}");
                    assert!(rel(fit.natural_frequency_hz, model.natural_hz).abs() < F_TOL);
                    assert!(rel(fit.damping_ratio, model.damping).abs() < ZETA_TOL);
                }
                None => {}
            }
        }
    }
}
