//! `stagecal bench soak --minutes N`: a child `stagecal serve` runs full-rate live
//! sessions (the `throughput` preset: 102.4 kS/s × 5 channels, recording on, speed 1)
//! back to back for N minutes, under steady HTTP polling and with SSE viewers that
//! connect and drop (one of them reads slowly, so the viewer-drop path runs too).
//! Every 10 s it samples the daemon's RSS and CPU; at the end it prints the RSS slope
//! (least-squares line of RSS on time, kB/min, over the whole run and after the first
//! tenth), the samples dropped (must be 0) and the viewer drops.
//!
//! Everything goes to 127.0.0.1 only, bounded in count and time.

use super::http::{create, session_json};
use super::{cpu_seconds, http, start_daemon};
use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Resident set size of a process, KiB (`VmRSS`).
fn rss_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// Least-squares slope of y on x (`None` with fewer than 2 distinct x).
pub fn slope(points: &[(f64, f64)]) -> Option<f64> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// An SSE viewer: follows a session's events for `hold`, reading `pause` apart; returns
/// the bytes read.
fn viewer(addr: std::net::SocketAddr, id: &str, hold: Duration, pause: Duration) -> u64 {
    let Ok(mut s) = std::net::TcpStream::connect(addr) else {
        return 0;
    };
    let _ = s.set_read_timeout(Some(Duration::from_secs(2)));
    let _ = write!(
        s,
        "GET /api/v1/sessions/{id}/events HTTP/1.1\r\nHost: {addr}\r\nAccept: text/event-stream\r\n\r\n"
    );
    let t = Instant::now();
    let mut buf = [0u8; 4096];
    let mut bytes = 0;
    while t.elapsed() < hold {
        match s.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => bytes += n as u64,
        }
        std::thread::sleep(pause);
    }
    bytes
}

/// Runs the soak.
pub fn run(minutes: f64, viewers: usize) -> anyhow::Result<()> {
    anyhow::ensure!(
        minutes.is_finite() && minutes > 0.0 && minutes <= 24.0 * 60.0,
        "--minutes must be between 0 and 1440, got {minutes}"
    );
    let (_dir, rec, cfg) = super::scratch("soak", "")?;
    let mut d = start_daemon(&cfg)?;
    let (pid, addr) = (d.child.id(), d.addr);
    let total = Duration::from_secs_f64(minutes * 60.0);
    crate::outln!(
        "bench soak: {minutes} min of full-rate live sessions (throughput preset: 102.4 kS/s x 5 channels, recording, speed 1) under HTTP polling and {viewers} SSE viewers (child pid {pid})"
    )?;
    // Sessions of about ten minutes each (32 points), back to back; a recording of
    // ten minutes at this rate is about 1.1 GB, deleted when its session ends.
    let session_s = (total.as_secs_f64()).min(600.0);
    let hold_s = ((session_s - 1.0) / 32.0 - 1.2).clamp(0.05, 600.0);
    let body = format!(
        r#"{{"source":{{"kind":"sim","preset":"throughput","speed":1.0,"hold_s":{hold_s:.3}}},"record":true}}"#
    );
    let stop = Arc::new(AtomicBool::new(false));
    let current = Arc::new(std::sync::Mutex::new(String::new()));
    let polls = Arc::new(AtomicU64::new(0));
    let poll_errors = Arc::new(AtomicU64::new(0));
    let mut threads = Vec::new();
    // Steady polling: the session and the metrics, ten times a second.
    {
        let (stop, current, polls, errors) = (
            stop.clone(),
            current.clone(),
            polls.clone(),
            poll_errors.clone(),
        );
        threads.push(std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let id = crate::sync::lock(&current, "soak session id").clone();
                for path in [format!("/api/v1/sessions/{id}"), "/metrics".to_string()] {
                    match http(addr, "GET", &path, "") {
                        Ok((200, _)) => polls.fetch_add(1, Ordering::Relaxed),
                        _ => errors.fetch_add(1, Ordering::Relaxed),
                    };
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        }));
    }
    // Viewers that come and go; the last one is slow (reads every 300 ms).
    for v in 0..viewers {
        let (stop, current) = (stop.clone(), current.clone());
        threads.push(std::thread::spawn(move || {
            let mut k = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let id = crate::sync::lock(&current, "soak session id").clone();
                let slow = v + 1 == viewers;
                let hold = Duration::from_millis(if slow { 20_000 } else { 1000 + 700 * (k % 5) });
                let pause = Duration::from_millis(if slow { 300 } else { 0 });
                viewer(addr, &id, hold, pause);
                k += 1;
            }
        }));
    }
    let t0 = Instant::now();
    let cpu0 = cpu_seconds(pid).unwrap_or(0.0);
    let mut samples: Vec<(f64, f64)> = Vec::new();
    let mut sessions: Vec<serde_json::Value> = Vec::new();
    let mut next_sample = Duration::ZERO;
    let mut session: Option<serde_json::Value> = None;
    crate::outln!("  {:>7}  {:>10}  {:>9}", "t (s)", "RSS (kB)", "CPU (%)")?;
    let mut last_cpu = (0.0, cpu0);
    while t0.elapsed() < total {
        crate::outcome::interrupted()?;
        // Keep one session running.
        let running = match &session {
            Some(v) => {
                let id = v["id"].as_str().unwrap_or_default();
                let s = session_json(addr, id)?;
                if s["state"] == "running" {
                    true
                } else {
                    if let Some(r) = s["recording"].as_str() {
                        let _ = std::fs::remove_file(rec.join(r));
                    }
                    sessions.push(s);
                    false
                }
            }
            None => false,
        };
        if !running {
            let v = create(addr, &body)?;
            *crate::sync::lock(&current, "soak session id") =
                v["id"].as_str().unwrap_or_default().to_string();
            session = Some(v);
        }
        if t0.elapsed() >= next_sample {
            let t = t0.elapsed().as_secs_f64();
            let rss = rss_kib(pid).unwrap_or(0) as f64;
            let cpu = cpu_seconds(pid).unwrap_or(0.0);
            let pct = if t > last_cpu.0 {
                (cpu - last_cpu.1) / (t - last_cpu.0) * 100.0
            } else {
                0.0
            };
            last_cpu = (t, cpu);
            crate::outln!("  {t:>7.0}  {rss:>10.0}  {pct:>9.1}")?;
            samples.push((t, rss));
            next_sample += Duration::from_secs(10);
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    if let Some(v) = session.take() {
        let id = v["id"].as_str().unwrap_or_default().to_string();
        let (st, b) = http(addr, "POST", &format!("/api/v1/sessions/{id}/stop"), "")?;
        anyhow::ensure!(st == 200, "stop {id}: {st} {b}");
        sessions.push(session_json(addr, &id)?);
    }
    stop.store(true, Ordering::Relaxed);
    for t in threads {
        let _ = t.join();
    }
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds(pid).unwrap_or(0.0) - cpu0;
    let (_, metrics) = http(addr, "GET", "/metrics", "")?;
    let metric = |name: &str| {
        metrics
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().last())
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    let per_min = |pts: &[(f64, f64)]| slope(pts).map_or(f64::NAN, |s| s * 60.0);
    let warm = samples.len() / 10;
    let mut dropped = 0u64;
    let mut samples_in = 0u64;
    for s in &sessions {
        let p = &s["progress"];
        dropped += p["dropped_samples"].as_u64().unwrap_or(0);
        samples_in += p["samples"].as_u64().unwrap_or(0);
        crate::outln!(
            "  session {}: {}, {} points, {} samples, dropped samples {}, viewer drops {}",
            s["id"].as_str().unwrap_or(""),
            s["state"].as_str().unwrap_or(""),
            p["points"],
            p["samples"],
            p["dropped_samples"],
            p["viewer_drops"]
        )?;
    }
    crate::outln!(
        "  RSS: {:.0} kB at the start, {:.0} kB at the end; slope {:.1} kB/min over the run, {:.1} kB/min after the first tenth",
        samples.first().map_or(0.0, |s| s.1),
        samples.last().map_or(0.0, |s| s.1),
        per_min(&samples),
        per_min(&samples[warm..])
    )?;
    crate::outln!(
        "  {} sessions, {samples_in} samples, dropped samples {dropped}; viewer drops {} (stagecal_viewer_events_dropped_total); polls {} ok, {} failed",
        sessions.len(),
        metric("stagecal_viewer_events_dropped_total"),
        polls.load(Ordering::Relaxed),
        poll_errors.load(Ordering::Relaxed)
    )?;
    crate::outln!(
        "  daemon CPU: {cpu:.0} s over {wall:.0} s = {:.1} % of one core",
        cpu / wall * 100.0
    )?;
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status();
    let _ = d.child.wait();
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_slope_is_the_least_squares_line() {
        // y = 2x + 1 exactly: slope 2. With (0,0),(1,1),(2,4): mean x 1, mean y 5/3,
        // Sxy = (−1)(−5/3) + 0 + (1)(7/3) = 4, Sxx = 2: slope 2.
        assert_eq!(
            super::slope(&[(0.0, 1.0), (1.0, 3.0), (2.0, 5.0)]),
            Some(2.0)
        );
        assert_eq!(
            super::slope(&[(0.0, 0.0), (1.0, 1.0), (2.0, 4.0)]),
            Some(2.0)
        );
        assert_eq!(super::slope(&[(1.0, 1.0)]), None);
        assert_eq!(super::slope(&[(1.0, 1.0), (1.0, 2.0)]), None);
    }
}
