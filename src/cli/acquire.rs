//! `stagecal acquire --to URL`: the twin as an external acquisition process. It
//! creates a stream session on the daemon at URL (`POST /api/v1/sessions`,
//! `{"source": {"kind": "stream"}}`), then runs the twin paced at `--speed` and streams
//! its recording, format v1 written by the same writer as every recording, as the body
//! of one `POST /api/v1/sessions/{id}/stream` (chunked), a chunk closed after every read
//! of the device. It prints the daemon's answer: the finished session, or the error
//! that ended it. SIGHUP, SIGINT and SIGTERM stop the twin: the stream is finished
//! with its footer, the daemon's run is a partial one (it ended before its program's
//! end), and the exit status is 3, as with `acquire --out`.
//!
//! The body is produced on a blocking thread into a bounded channel: when the daemon
//! reads slower than the twin produces, the writer waits (and the twin, paced in wall
//! time like a device, loses the reads its FIFO could not hold, which the recording
//! shows as gaps: what a real DAQ would do).

use super::AcquireArgs;
use crate::format::RecordingWriter;
use crate::model::Frame;
use crate::outcome::Outcome;
use crate::source::live::{LiveSource, Step};
use crate::source::sim::{SimConfig, Simulation};
use crate::source::twin::Twin;
use anyhow::Context;
use axum::body::Bytes;
use std::pin::Pin;
use std::task::{Context as TaskContext, Poll};

/// Pieces of the body waiting for the connection (a piece is a closed chunk).
const BODY_AHEAD: usize = 8;

/// Where the daemon is: `http://HOST[:PORT][/PREFIX]`.
struct Target {
    host: String,
    port: u16,
    prefix: String,
    url: String,
}

/// `--to URL` cannot be used (exit 2): not a URL, or a daemon that is not there or
/// refuses the session.
fn unusable(url: &str, why: impl std::fmt::Display) -> anyhow::Error {
    crate::outcome::Unusable::new(
        format!("--to {url}"),
        std::io::Error::other(why.to_string()),
    )
    .into()
}

impl Target {
    fn parse(url: &str) -> anyhow::Result<Target> {
        let uri: hyper::Uri = url
            .parse()
            .map_err(|e| unusable(url, format!("is not a URL (http://HOST:PORT): {e}")))?;
        if uri.scheme_str() != Some("http") {
            return Err(unusable(
                url,
                "is not an http:// URL (http://HOST:PORT, as `stagecal serve` prints it)",
            ));
        }
        let host = uri
            .host()
            .ok_or_else(|| unusable(url, "has no host (http://HOST:PORT)"))?
            .trim_start_matches('[')
            .trim_end_matches(']')
            .to_string();
        Ok(Target {
            host,
            port: uri.port_u16().unwrap_or(80),
            prefix: uri.path().trim_end_matches('/').to_string(),
            url: url.to_string(),
        })
    }
}

/// A request body: one piece (with its length), or the pieces of a channel (chunked).
enum ReqBody {
    Once(Option<Bytes>),
    Chan(tokio::sync::mpsc::Receiver<Vec<u8>>),
}

impl hyper::body::Body for ReqBody {
    type Data = Bytes;
    type Error = std::convert::Infallible;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut TaskContext<'_>,
    ) -> Poll<Option<Result<hyper::body::Frame<Bytes>, Self::Error>>> {
        let frame = |b: Bytes| Some(Ok(hyper::body::Frame::data(b)));
        match self.get_mut() {
            ReqBody::Once(b) => Poll::Ready(b.take().and_then(frame)),
            ReqBody::Chan(rx) => rx.poll_recv(cx).map(|v| v.and_then(|v| frame(v.into()))),
        }
    }

    fn is_end_stream(&self) -> bool {
        matches!(self, ReqBody::Once(None))
    }

    fn size_hint(&self) -> hyper::body::SizeHint {
        match self {
            ReqBody::Once(b) => {
                hyper::body::SizeHint::with_exact(b.as_ref().map_or(0, |b| b.len() as u64))
            }
            ReqBody::Chan(_) => hyper::body::SizeHint::default(),
        }
    }
}

/// One request on its own connection: the status and the body of the answer.
async fn request(
    t: &Target,
    path: &str,
    token: Option<&str>,
    content_type: &str,
    body: ReqBody,
) -> anyhow::Result<(u16, Vec<u8>)> {
    use hyper::body::Body as _;
    let what = || format!("{}: POST {path}", t.url);
    // No daemon there (refused, no route, a name that does not resolve): the URL
    // cannot be used.
    let tcp = tokio::net::TcpStream::connect((t.host.as_str(), t.port))
        .await
        .map_err(|e| unusable(&t.url, format!("cannot connect: {e}")))?;
    let _ = tcp.set_nodelay(true);
    let (mut sender, conn) =
        hyper::client::conn::http1::handshake(hyper_util::rt::TokioIo::new(tcp))
            .await
            .with_context(what)?;
    let conn = tokio::spawn(conn);
    let mut req = hyper::Request::post(format!("{}{path}", t.prefix))
        .header(hyper::header::HOST, format!("{}:{}", t.host, t.port))
        .header(hyper::header::CONTENT_TYPE, content_type);
    if let Some(token) = token {
        // A token that is no HTTP header value (a line break, a byte above 127) is
        // the user's input, not an internal error.
        if hyper::header::HeaderValue::from_str(&format!("Bearer {token}")).is_err() {
            return Err(crate::outcome::Unusable::new(
                "--token",
                std::io::Error::other(
                    "is not an HTTP header value: visible ASCII characters only, as the daemon's auth_token",
                ),
            )
            .into());
        }
        req = req.header(hyper::header::AUTHORIZATION, format!("Bearer {token}"));
    }
    let res = sender
        .send_request(req.body(body).context("building the request")?)
        .await
        .with_context(what)?;
    let status = res.status().as_u16();
    let mut body = res.into_body();
    let mut out = Vec::new();
    while let Some(frame) =
        futures_util::future::poll_fn(|cx| Pin::new(&mut body).poll_frame(cx)).await
    {
        if let Ok(data) = frame.with_context(what)?.into_data() {
            out.extend_from_slice(&data);
        }
    }
    conn.abort();
    Ok((status, out))
}

/// The `message` of the daemon's JSON error, else the body as text.
fn message(body: &[u8]) -> String {
    serde_json::from_slice::<serde_json::Value>(body)
        .ok()
        .and_then(|v| v["error"]["message"].as_str().map(str::to_string))
        .unwrap_or_else(|| String::from_utf8_lossy(body).trim().to_string())
}

/// A `Write` into the body channel: bytes are gathered and sent at each flush (the
/// writer flushes once per closed chunk).
struct BodyWrite {
    tx: tokio::sync::mpsc::Sender<Vec<u8>>,
    buf: Vec<u8>,
}

impl std::io::Write for BodyWrite {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.buf.extend_from_slice(b);
        Ok(b.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let piece = std::mem::take(&mut self.buf);
        self.tx.blocking_send(piece).map_err(|_| {
            std::io::Error::new(
                std::io::ErrorKind::BrokenPipe,
                "the daemon stopped reading the stream",
            )
        })
    }
}

/// The twin into the body: every frame written, a chunk closed after each read (the
/// last channel's block) and the file finished with its footer, also when a signal
/// stops it first.
fn produce(
    sim: Simulation,
    speed: f64,
    tx: tokio::sync::mpsc::Sender<Vec<u8>>,
) -> anyhow::Result<Produced> {
    let last_channel = sim.session().channels.last().map(|c| c.channel);
    let mut w = RecordingWriter::streaming(
        "the stream",
        BodyWrite {
            tx,
            buf: Vec::new(),
        },
    )?;
    // The twin's end, or a signal (looked at between frames, the twin's pacing is at
    // most a read of the device), ends the stream; the sender keeps the channel open.
    let (_keep, control) = flume::bounded(1);
    let mut twin = Twin::new(sim, speed);
    let mut stopped = None;
    while let Step::Frame(f) = twin.next(&control) {
        w.write_frame(&f)?;
        if matches!(&f, Frame::Block { block, .. } if Some(block.channel) == last_channel) {
            w.flush()?;
        }
        if let Err(i) = crate::outcome::interrupted() {
            stopped = Some(i);
            break;
        }
    }
    // The stream ends with its footer either way. A producer sends no `/events` (the
    // daemon refuses them), so a stop is not said in the stream: the daemon's run is
    // one that ended before its program's end, and `acquire` says why on stderr.
    let (summary, mut out) = w.finish()?;
    std::io::Write::flush(&mut out)?;
    Ok(Produced {
        messages: summary.total_messages(),
        stopped,
    })
}

/// What [`produce`] streamed.
struct Produced {
    /// Messages written.
    messages: u64,
    /// The signal that stopped the twin before its program's end.
    stopped: Option<crate::outcome::Interrupted>,
}

/// `acquire --to URL`. See the module docs.
pub(super) fn acquire_to(
    args: &AcquireArgs,
    url: &str,
    mut config: SimConfig,
) -> anyhow::Result<Outcome> {
    let t = Target::parse(url)?;
    let token = args
        .token
        .clone()
        .or_else(|| std::env::var("STAGECAL_TOKEN").ok());
    let speed = args.speed;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let create = serde_json::json!({ "source": { "kind": "stream" } });
        let (status, body) = request(
            &t,
            "/api/v1/sessions",
            token.as_deref(),
            "application/json",
            ReqBody::Once(Some(create.to_string().into())),
        )
        .await?;
        if status != 201 {
            // A missing or wrong token, a Host it does not serve, its sessions all
            // taken: the daemon at URL cannot be used as given.
            let hint = if status == 401 {
                " (give its auth_token with --token or STAGECAL_TOKEN)"
            } else {
                ""
            };
            return Err(unusable(
                url,
                format!("the daemon refused a stream session: {status}: {}{hint}", message(&body)),
            ));
        }
        let view: serde_json::Value = serde_json::from_slice(&body).context("the daemon's answer")?;
        let id = view["id"].as_str().context("the daemon's answer has no session id")?.to_string();
        // The recording's header names the daemon's session.
        config.session.session_id = id.clone();
        let sim = Simulation::new(config)?;
        let (tx, rx) = tokio::sync::mpsc::channel(BODY_AHEAD);
        let producer = tokio::task::spawn_blocking(move || produce(sim, speed, tx));
        let answer = request(
            &t,
            &format!("/api/v1/sessions/{id}/stream"),
            token.as_deref(),
            "application/x-mcap",
            ReqBody::Chan(rx),
        )
        .await;
        let produced = producer.await.context("the twin's thread")?;
        let (status, body) = answer?;
        if status == 409 && message(&body).contains(crate::daemon::stream::STOPPED_WHILE_STREAMING) {
            // Stopped under the producer (a stop request, the daemon's shutdown): what
            // it received is recorded, a partial run, as a signal makes of `--out`.
            crate::outcome::warn(&format!(
                "warning: {url}: session {id}: {}; the run is partial",
                message(&body)
            ));
            return Ok(Outcome::Warnings);
        }
        if status != 200 {
            // The daemon's words first: a producer error after it refused is its echo.
            anyhow::bail!("{url}: session {id}: the daemon ended the stream: {status}: {}", message(&body));
        }
        let Produced { messages, stopped } = produced?;
        let view: serde_json::Value = serde_json::from_slice(&body).context("the daemon's answer")?;
        let p = &view["progress"];
        crate::outln!(
            "{} {id}: {messages} messages streamed; {} points, {} samples, {:.1} s of data; recording {}",
            view["state"].as_str().unwrap_or("?"),
            p["points"],
            p["samples"],
            p["elapsed_s"].as_f64().unwrap_or(0.0),
            view["recording"].as_str().unwrap_or("(none)")
        )?;
        if let Some(i) = stopped {
            // As `acquire --out`: a run cut short is a result with a warning.
            crate::outcome::warn(&format!(
                "warning: {i}: session {id} holds a partial run, finalized by the daemon"
            ));
            return Ok(Outcome::Warnings);
        }
        let warnings = view["report"]["runs"]
            .as_array()
            .is_some_and(|r| r.iter().any(|r| r["warnings"].as_array().is_some_and(|w| !w.is_empty())));
        Ok(if warnings { Outcome::Warnings } else { Outcome::Ok })
    })
}
