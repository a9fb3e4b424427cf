//! The benches' HTTP side: a blocking one-request client ([`http`]) and its JSON
//! helpers for the session API, the concurrent load generator ([`http_load`], loopback
//! only, bounded in count and time) and the CPU time of a process ([`cpu_seconds`]).

use std::time::Instant;

/// One blocking HTTP/1.1 request on loopback; returns (status, body).
pub fn http(
    addr: std::net::SocketAddr,
    method: &str,
    path: &str,
    body: &str,
) -> anyhow::Result<(u16, String)> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr)?;
    s.set_read_timeout(Some(std::time::Duration::from_secs(30)))?;
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )?;
    let mut out = String::new();
    s.read_to_string(&mut out)?;
    let status = out.get(9..12).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = out
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    Ok((status, body))
}

pub(super) fn session_json(
    addr: std::net::SocketAddr,
    id: &str,
) -> anyhow::Result<serde_json::Value> {
    let (st, body) = http(addr, "GET", &format!("/api/v1/sessions/{id}"), "")?;
    anyhow::ensure!(st == 200, "GET session {id}: {st} {body}");
    Ok(serde_json::from_str(&body)?)
}

pub(super) fn create(addr: std::net::SocketAddr, body: &str) -> anyhow::Result<serde_json::Value> {
    let (st, b) = http(addr, "POST", "/api/v1/sessions", body)?;
    anyhow::ensure!(st == 201, "POST /api/v1/sessions: {st} {b}");
    Ok(serde_json::from_str(&b)?)
}

/// Load figures of one HTTP load run.
#[derive(Debug, Clone)]
pub struct HttpLoad {
    /// Requests completed.
    pub requests: u64,
    /// Requests that failed (connection error or non-200).
    pub errors: u64,
    /// Wall time, s.
    pub seconds: f64,
    /// Median latency, ms.
    pub p50_ms: f64,
    /// 99th percentile latency, ms.
    pub p99_ms: f64,
}

/// `connections` concurrent keep-alive HTTP/1.1 clients sending `GET path` to `addr`
/// for `seconds` (loopback only; bounded in count and time).
pub async fn http_load(
    addr: std::net::SocketAddr,
    path: &str,
    connections: usize,
    seconds: f64,
) -> HttpLoad {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let deadline = tokio::time::Instant::now() + std::time::Duration::from_secs_f64(seconds);
    let start = Instant::now();
    let mut tasks = Vec::new();
    for _ in 0..connections {
        let path = path.to_string();
        tasks.push(tokio::spawn(async move {
            let mut lat = Vec::new();
            let mut errors = 0u64;
            let req = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\n\r\n");
            let mut buf = vec![0u8; 1 << 16];
            'conn: while tokio::time::Instant::now() < deadline {
                let Ok(mut s) = tokio::net::TcpStream::connect(addr).await else {
                    errors += 1;
                    tokio::time::sleep(std::time::Duration::from_millis(10)).await;
                    continue;
                };
                let _ = s.set_nodelay(true);
                while tokio::time::Instant::now() < deadline {
                    let t = Instant::now();
                    if s.write_all(req.as_bytes()).await.is_err() {
                        errors += 1;
                        continue 'conn;
                    }
                    // Read one response: headers, then Content-Length bytes.
                    let mut got: Vec<u8> = Vec::new();
                    let (head_end, len) = loop {
                        match s.read(&mut buf).await {
                            Ok(0) | Err(_) => {
                                errors += 1;
                                continue 'conn;
                            }
                            Ok(n) => got.extend_from_slice(&buf[..n]),
                        }
                        if let Some(i) = got.windows(4).position(|w| w == b"\r\n\r\n") {
                            let head = String::from_utf8_lossy(&got[..i]).to_ascii_lowercase();
                            let len = head
                                .lines()
                                .find_map(|l| l.strip_prefix("content-length:"))
                                .and_then(|v| v.trim().parse::<usize>().ok())
                                .unwrap_or(0);
                            if !head.starts_with("http/1.1 200") {
                                errors += 1;
                            }
                            break (i + 4, len);
                        }
                    };
                    while got.len() < head_end + len {
                        match s.read(&mut buf).await {
                            Ok(0) | Err(_) => {
                                errors += 1;
                                continue 'conn;
                            }
                            Ok(n) => got.extend_from_slice(&buf[..n]),
                        }
                    }
                    lat.push(t.elapsed().as_secs_f64() * 1e3);
                }
            }
            (lat, errors)
        }));
    }
    let mut all = Vec::new();
    let mut errors = 0;
    for t in tasks {
        if let Ok((l, e)) = t.await {
            all.extend(l);
            errors += e;
        }
    }
    let secs = start.elapsed().as_secs_f64();
    all.sort_by(|a, b| a.total_cmp(b));
    let pct = |p: f64| {
        if all.is_empty() {
            0.0
        } else {
            all[((all.len() as f64 - 1.0) * p).round() as usize]
        }
    };
    HttpLoad {
        requests: all.len() as u64,
        errors,
        seconds: secs,
        p50_ms: pct(0.5),
        p99_ms: pct(0.99),
    }
}

/// CPU time (user + system) of a process, s, from `/proc/PID/stat`.
pub fn cpu_seconds(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}
