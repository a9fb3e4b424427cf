//! Which requests the daemon answers at all: the checks against cross-site requests
//! and DNS rebinding, run by one middleware on every route (`api::router`), the
//! fallback and the 405s included, before the token, the body limit and the handlers.
//!
//! A browser lets any page send a "simple" request anywhere: a POST whose
//! `Content-Type` is `text/plain`, `application/x-www-form-urlencoded` or
//! `multipart/form-data` leaves without a CORS preflight, so without a token a page open
//! on the lab PC could start and stop sessions. And a page under a name its author
//! controls, re-pointed at 127.0.0.1 (DNS rebinding), is same-origin with the daemon for
//! the browser: it could read everything and send anything. Hence:
//!
//! - **Host**, on every request (rebinding reads data too): the host of `Host` (and of
//!   an absolute request target) must be one the daemon serves ([`Guard::serves`]), else
//!   421 Misdirected Request (RFC 9110 15.5.20: not a host this server answers for).
//!   Without `Host` (HTTP/1.0) a request passes: a browser always sends it.
//! - **Origin**, on a mutating request: when present it must be the daemon's own
//!   ([`Guard::own_origin`]), else 403. `Origin: null` (sandboxed frames, `file:` pages,
//!   some redirects) is refused.
//! - **Content-Type**, on a mutating request: `application/json` (the stream route:
//!   `application/x-mcap` or `application/octet-stream`), else 415; a request without a
//!   body may leave it out (`curl -XPOST .../stop`). None of those types is one a page
//!   can send elsewhere without a preflight, and the daemon answers no preflight (it
//!   sends no CORS headers), so the browser never sends the request itself.
//!
//! Mutating is every method but GET, HEAD and OPTIONS, as for the token.

use axum::http::header::{CONTENT_LENGTH, CONTENT_TYPE, HOST, ORIGIN, TRANSFER_ENCODING};
use axum::http::{HeaderMap, Method, StatusCode, Uri};
use std::net::{IpAddr, SocketAddr};

/// The route whose body is a producer's MCAP stream (`api::router`).
pub const STREAM_ROUTE: &str = "/api/v1/sessions/{id}/stream";

/// The media types the stream route takes: MCAP's own, and the generic binary type the
/// API description documents (what a generic client sends for a byte string).
pub const STREAM_TYPES: [&str; 2] = ["application/x-mcap", "application/octet-stream"];

/// What the daemon serves: the hosts and its port.
#[derive(Debug, Clone)]
pub struct Guard {
    /// The hosts served, each in [`crate::config::host_entry`]'s form.
    hosts: Vec<String>,
    /// Bound to an unspecified address (0.0.0.0, ::): any IP literal is served as well.
    any_ip: bool,
    /// The port the daemon is bound to.
    port: u16,
    /// Whether the listener serves HTTPS (`[daemon] tls_cert`): its own origin is
    /// then `https://H:PORT`.
    tls: bool,
}

/// A refused request: its status and the sentence of its error.
pub type Refusal = (StatusCode, String);

impl Guard {
    /// The hosts a daemon bound to `bound` serves: its IP, `localhost`, `127.0.0.1`,
    /// `::1`, and `allowed` (`daemon.allowed_hosts`, checked at config load; an entry
    /// that is not a host is left out). Bound to an unspecified address, the daemon
    /// answers on every address of the machine, which a client may name by any of its
    /// IPs: every IP literal is served then. A literal cannot be rebound (DNS rebinding
    /// needs a name the attacker's DNS answers for), so this opens nothing to it.
    pub fn new(allowed: &[String], bound: SocketAddr) -> Guard {
        let mut hosts: Vec<String> = Vec::new();
        let own = (!bound.ip().is_unspecified()).then(|| bound.ip().to_string());
        let always = ["localhost", "127.0.0.1", "::1"].map(String::from);
        let listed = allowed
            .iter()
            .filter_map(|h| crate::config::host_entry(h).ok());
        for h in own.into_iter().chain(always).chain(listed) {
            if !hosts.contains(&h) {
                hosts.push(h);
            }
        }
        Guard {
            hosts,
            any_ip: bound.ip().is_unspecified(),
            port: bound.port(),
            tls: false,
        }
    }

    /// The hosts served, as the 421 states them.
    fn served(&self) -> String {
        let mut s = self
            .hosts
            .iter()
            .map(|h| {
                if h.contains(':') {
                    format!("[{h}]")
                } else {
                    h.clone()
                }
            })
            .collect::<Vec<_>>()
            .join(", ");
        if self.any_ip {
            s.push_str(" and any IP address (bound to an unspecified address)");
        }
        s
    }

    /// Whether `host` (as written in `Host` or an origin, without its port: a name, an
    /// IPv4 address or a bracketed IPv6 address) is one the daemon serves. Names compare
    /// without case and without a trailing dot.
    pub fn serves(&self, host: &str) -> bool {
        let ip = match host.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
            Some(inner) => match inner.parse::<std::net::Ipv6Addr>() {
                Ok(v6) => Some(IpAddr::V6(v6)),
                Err(_) => return false,
            },
            None => host.parse::<std::net::Ipv4Addr>().ok().map(IpAddr::V4),
        };
        match ip {
            Some(ip) => self.any_ip || self.hosts.contains(&ip.to_string()),
            None => {
                // An IPv6 address is served only in brackets, as `Host` writes it.
                let name = host.strip_suffix('.').unwrap_or(host).to_ascii_lowercase();
                !name.is_empty() && !name.contains(':') && self.hosts.contains(&name)
            }
        }
    }

    /// The guard of a listener that serves HTTPS (`tls`) or HTTP.
    pub fn with_tls(mut self, tls: bool) -> Guard {
        self.tls = tls;
        self
    }

    /// Whether `origin` is the daemon's own: `http://H:PORT` (`https://` when the
    /// listener serves HTTPS) with `H` a host it serves and `PORT` the port it is bound
    /// to (no port: 80, or 443). Also an origin whose authority
    /// is the request's own `Host` (`host_header`), `http` or `https`, with `H` served:
    /// a reverse proxy that passes `Host` on serves the console under its own scheme
    /// and port, and a browser sends as `Host` the authority of the URL the page asked
    /// for, so the two are equal only for a page of that very authority.
    pub fn own_origin(&self, origin: &str, host_header: Option<&str>) -> bool {
        let lower = origin.to_ascii_lowercase();
        let (https, authority) = match (
            lower.strip_prefix("http://"),
            lower.strip_prefix("https://"),
        ) {
            (Some(a), _) => (false, a),
            (_, Some(a)) => (true, a),
            _ => return false,
        };
        let Some((host, port)) = split_authority(authority) else {
            return false;
        };
        if !self.serves(host) {
            return false;
        }
        let default_port = if https { 443 } else { 80 };
        let direct = https == self.tls && port.unwrap_or(default_port) == self.port;
        // Over the daemon's own HTTPS no page of it has an http origin.
        let same_as_host =
            (https || !self.tls) && host_header.is_some_and(|h| h.eq_ignore_ascii_case(authority));
        direct || same_as_host
    }

    /// Checks a request: `Ok` to go on, else the status and the sentence to answer.
    /// `route` is the matched route template (`None`: no route matched).
    pub fn check(
        &self,
        method: &Method,
        route: Option<&str>,
        uri: &Uri,
        headers: &HeaderMap,
    ) -> Result<(), Refusal> {
        let mut host_header = None;
        for v in headers.get_all(HOST) {
            let h = v.to_str().unwrap_or("");
            self.check_host(h, "Host")?;
            host_header = Some(h);
        }
        if let Some(a) = uri.authority() {
            self.check_host(a.as_str(), "the request target")?;
        }
        if matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS) {
            return Ok(());
        }
        if let Some(o) = headers.get(ORIGIN) {
            let o = o.to_str().unwrap_or("");
            if !self.own_origin(o, host_header) {
                return Err((
                    StatusCode::FORBIDDEN,
                    format!(
                        "cross-site request refused: Origin {o:?} is not the daemon's own \
                         ({}://HOST:{} with HOST one it serves: {}); a page of another \
                         site cannot change the daemon's state",
                        if self.tls { "https" } else { "http" },
                        self.port,
                        self.served()
                    ),
                ));
            }
        }
        let (expected, shown): (&[&str], &str) = if route == Some(STREAM_ROUTE) {
            (
                &STREAM_TYPES,
                "application/x-mcap (or application/octet-stream)",
            )
        } else {
            (&["application/json"], "application/json")
        };
        match headers.get(CONTENT_TYPE) {
            Some(v) => {
                let given = v.to_str().unwrap_or("");
                let essence = given.split(';').next().unwrap_or("").trim();
                if !expected.iter().any(|e| essence.eq_ignore_ascii_case(e)) {
                    return Err((
                        StatusCode::UNSUPPORTED_MEDIA_TYPE,
                        format!(
                            "Content-Type {given:?} is not accepted by {method} {}: send Content-Type: {shown}",
                            uri.path()
                        ),
                    ));
                }
            }
            None if has_body(headers) => {
                return Err((
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                    format!(
                        "a request body without a Content-Type is not accepted by {method} {}: send Content-Type: {shown}",
                        uri.path()
                    ),
                ));
            }
            None => {}
        }
        Ok(())
    }

    fn check_host(&self, value: &str, what: &str) -> Result<(), Refusal> {
        let host = split_authority(value).map(|(h, _)| h);
        if host.is_some_and(|h| self.serves(h)) {
            return Ok(());
        }
        Err((
            StatusCode::MISDIRECTED_REQUEST,
            format!(
                "the host {:?} of {what} ({value:?}) is not one this daemon serves ({}): \
                 add it to daemon.allowed_hosts to serve it (a page under an unknown name \
                 is refused against DNS rebinding)",
                host.unwrap_or(value),
                self.served()
            ),
        ))
    }
}

/// `host[:port]` (an IPv6 host in brackets) into the host, brackets kept, and the port;
/// `None` when it is not of that shape (a user part, an unbracketed IPv6 address, a
/// port that is not a number).
fn split_authority(a: &str) -> Option<(&str, Option<u16>)> {
    let (host, port) = if a.starts_with('[') {
        let end = a.find(']')?;
        let rest = &a[end + 1..];
        let port = match rest {
            "" => None,
            r => Some(r.strip_prefix(':')?),
        };
        (&a[..=end], port)
    } else {
        match a.split_once(':') {
            Some((h, p)) => (h, Some(p)),
            None => (a, None),
        }
    };
    let port = match port {
        None => None,
        Some(p) if !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()) => Some(p.parse().ok()?),
        Some(_) => return None,
    };
    if host.is_empty() || host.contains(['@', '/', '?', '#', ' ']) {
        return None;
    }
    Some((host, port))
}

/// Whether a request has a body: a `Content-Length` other than 0, or a
/// `Transfer-Encoding` (chunked).
fn has_body(headers: &HeaderMap) -> bool {
    headers.contains_key(TRANSFER_ENCODING)
        || headers
            .get_all(CONTENT_LENGTH)
            .iter()
            .any(|v| v.to_str().map_or(true, |v| v.trim() != "0"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn guard(bind: &str, allowed: &[&str]) -> Guard {
        let allowed: Vec<String> = allowed.iter().map(|s| s.to_string()).collect();
        Guard::new(&allowed, bind.parse().unwrap())
    }

    #[test]
    fn hosts_served() {
        let g = guard("127.0.0.1:8750", &["Stage-PC.lab"]);
        for h in [
            "127.0.0.1",
            "localhost",
            "LOCALHOST",
            "localhost.",
            "[::1]",
            "[0:0::1]",
            "stage-pc.lab",
        ] {
            assert!(g.serves(h), "{h}");
        }
        for h in [
            "evil.example",
            "192.168.1.2",
            "::1",
            "[::2]",
            "",
            "[zz]",
            "localhost.evil.example",
        ] {
            assert!(!g.serves(h), "{h}");
        }
        let any = guard("0.0.0.0:8750", &[]);
        assert!(any.serves("192.168.1.2") && any.serves("[fe80::1]") && any.serves("localhost"));
        assert!(!any.serves("evil.example") && !any.serves("0.0.0.0.evil.example"));
        let lan = guard("192.168.1.20:8750", &[]);
        assert!(lan.serves("192.168.1.20") && !lan.serves("192.168.1.21"));
    }

    #[test]
    fn origins() {
        let g = guard("127.0.0.1:8750", &["stage-pc.lab"]);
        for o in [
            "http://127.0.0.1:8750",
            "HTTP://LOCALHOST:8750",
            "http://[::1]:8750",
            "http://stage-pc.lab:8750",
        ] {
            assert!(g.own_origin(o, None), "{o}");
        }
        for o in [
            "null",
            "http://evil.example",
            "http://evil.example:8750",
            "http://127.0.0.1:8751",
            "http://127.0.0.1",
            "https://127.0.0.1:8751",
            "ws://127.0.0.1:8750",
            "http://127.0.0.1:8750@evil.example",
            "",
        ] {
            assert!(!g.own_origin(o, Some("127.0.0.1:8750")), "{o}");
        }
        assert!(!g.own_origin("https://127.0.0.1:8750", None));
        // Over HTTPS the scheme of its own origin is https, and http is no longer it.
        let s = g.clone().with_tls(true);
        assert!(s.own_origin("https://127.0.0.1:8750", None));
        assert!(!s.own_origin("http://127.0.0.1:8750", None));
        assert!(!s.own_origin("http://127.0.0.1:8750", Some("127.0.0.1:8750")));
        assert!(s.own_origin("https://127.0.0.1:8750", Some("127.0.0.1:8750")));
        // Behind a proxy that passes Host on: the origin is the request's own authority.
        assert!(g.own_origin("https://stage-pc.lab", Some("stage-pc.lab")));
        assert!(!g.own_origin("https://evil.example", Some("evil.example")));
        assert!(!g.own_origin("https://stage-pc.lab", Some("stage-pc.lab:8750")));
        let on80 = guard("127.0.0.1:80", &[]);
        assert!(on80.own_origin("http://localhost", None));
    }

    #[test]
    fn authorities() {
        assert_eq!(split_authority("a:1"), Some(("a", Some(1))));
        assert_eq!(split_authority("[::1]:8750"), Some(("[::1]", Some(8750))));
        assert_eq!(split_authority("[::1]"), Some(("[::1]", None)));
        for bad in ["::1", "a:", "a:x", "[::1]x", "u@a", "a:99999", ""] {
            assert_eq!(split_authority(bad), None, "{bad}");
        }
    }
}
