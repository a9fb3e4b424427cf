//! The daemon's HTTP/1.1 server: the accept loop and the connections, with the limits
//! that keep one client from holding the daemon.
//!
//! `axum::serve` would do the accepting, but it gives no way to bound a connection that
//! trickles its request head, nor to end connections that outlive the shutdown
//! deadline. Here:
//! - at most [`Limits::max_connections`] connections are open; further clients wait in
//!   the kernel's accept queue (never an unbounded queue of ours);
//! - a request head must arrive within [`Limits::header_timeout`] (hyper's
//!   `header_read_timeout`), or the connection is closed;
//! - a request (reading its body and making its response) must finish within the
//!   router's timeout layer (`api::router`), so a body that never ends cannot hold a
//!   worker;
//! - with TLS (`super::tls`), each connection's handshake must end within
//!   [`Limits::header_timeout`] too, and nothing is served in clear;
//! - at shutdown the listener closes at once, every connection is asked to finish its
//!   request in flight and close, and [`Http::abort`] ends whatever is still open at the
//!   deadline.

use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::{watch, Semaphore};
use tokio::task::JoinSet;

/// What bounds the server.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Open connections at most.
    pub max_connections: usize,
    /// Longest time to receive a request head.
    pub header_timeout: Duration,
}

/// The running server.
pub struct Http {
    task: tokio::task::JoinHandle<()>,
}

impl Http {
    /// Serves `router` on `listener` until `stop` turns true: HTTPS through `tls` when
    /// given (every connection, nothing in clear), else HTTP.
    pub fn start(
        listener: TcpListener,
        router: Router,
        limits: Limits,
        stop: watch::Receiver<bool>,
        tls: Option<tokio_rustls::TlsAcceptor>,
    ) -> Http {
        Http {
            task: tokio::spawn(accept_loop(listener, router, limits, stop, tls)),
        }
    }

    /// Waits until every connection has closed (after `stop`), or until `deadline`;
    /// returns false when connections were still open then (they are closed).
    pub async fn finish(&mut self, deadline: tokio::time::Instant) -> bool {
        match tokio::time::timeout_at(deadline, &mut self.task).await {
            Ok(_) => true,
            Err(_) => {
                self.abort();
                false
            }
        }
    }

    /// Closes every connection now.
    pub fn abort(&self) {
        self.task.abort();
    }
}

async fn accept_loop(
    listener: TcpListener,
    router: Router,
    limits: Limits,
    mut stop: watch::Receiver<bool>,
    tls: Option<tokio_rustls::TlsAcceptor>,
) {
    // The permits bound the open connections; a permit returns when its task ends.
    let permits = Arc::new(Semaphore::new(limits.max_connections.max(1)));
    // Dropping the set (when this task is aborted at the deadline) aborts every
    // connection task with it.
    let mut conns = JoinSet::new();
    loop {
        let permit = tokio::select! {
            p = permits.clone().acquire_owned() => match p {
                Ok(p) => p,
                Err(_) => break,
            },
            _ = stop.wait_for(|v| *v) => break,
        };
        let accepted = tokio::select! {
            a = listener.accept() => a,
            _ = stop.wait_for(|v| *v) => break,
        };
        // Reap finished connections so the set stays as small as the open ones.
        while conns.try_join_next().is_some() {}
        let (stream, remote) = match accepted {
            Ok(a) => a,
            Err(e) => {
                // Out of file descriptors and the like: wait a moment, never spin.
                tracing::warn!(error = %e, "cannot accept a connection");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let _ = stream.set_nodelay(true);
        let (router, stop) = (router.clone(), stop.clone());
        match tls.clone() {
            None => conns.spawn(connection(stream, remote, router, limits, stop, permit)),
            Some(acceptor) => conns.spawn(async move {
                // The handshake is bounded as a request head is: a client that opens a
                // connection and says nothing holds its permit no longer.
                match tokio::time::timeout(limits.header_timeout, acceptor.accept(stream)).await {
                    Ok(Ok(s)) => connection(s, remote, router, limits, stop, permit).await,
                    Ok(Err(e)) => {
                        tracing::debug!(%remote, error = %e, "TLS handshake failed");
                    }
                    Err(_) => tracing::debug!(%remote, "TLS handshake timed out"),
                }
            }),
        };
    }
    drop(listener);
    // Every connection finishes its request in flight and closes.
    while conns.join_next().await.is_some() {}
}

async fn connection<S>(
    stream: S,
    remote: SocketAddr,
    router: Router,
    limits: Limits,
    mut stop: watch::Receiver<bool>,
    _permit: tokio::sync::OwnedSemaphorePermit,
) where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
{
    use tower::ServiceExt;
    let service = router.map_request(move |mut req: hyper::Request<hyper::body::Incoming>| {
        req.extensions_mut()
            .insert(axum::extract::ConnectInfo(remote));
        req.map(axum::body::Body::new)
    });
    let service = hyper_util::service::TowerToHyperService::new(service);
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder
        .timer(TokioTimer::new())
        .header_read_timeout(limits.header_timeout);
    let conn = builder
        .serve_connection(TokioIo::new(stream), service)
        .with_upgrades();
    tokio::pin!(conn);
    let mut stopping = false;
    loop {
        tokio::select! {
            r = conn.as_mut() => {
                if let Err(e) = r {
                    tracing::debug!(%remote, error = %e, "connection ended with an error");
                }
                return;
            }
            _ = stop.wait_for(|v| *v), if !stopping => {
                stopping = true;
                conn.as_mut().graceful_shutdown();
            }
        }
    }
}
