//! HTTPS on the daemon's own listener, with a certificate made in the test (`openssl
//! req`) and an outside client (`curl --cacert`): the API, a token's POST, the event
//! stream and a producer's stream route over HTTPS; nothing in clear on that port; a
//! missing, mismatched or half-given certificate refused at start. Without openssl or
//! curl the test says in one line that it skipped (a failure under
//! `STAGECAL_REQUIRE_FLEET=1`, which `.ci/run` sets once it has installed them).

use super::*;
use stagecal::store::Store;
use stagecal::users::Role;
use std::path::Path;
use std::process::Command;

fn tool(test: &str, name: &str) -> bool {
    let found = Command::new(name).arg("--version").output().is_ok()
        || Command::new(name).arg("version").output().is_ok();
    if !found {
        let why = format!("{name} is not installed");
        assert!(
            std::env::var_os("STAGECAL_REQUIRE_FLEET").is_none_or(|v| v != "1"),
            "{test}: STAGECAL_REQUIRE_FLEET=1 but {why}"
        );
        eprintln!("{test}: skipped: {why}");
    }
    found
}

/// A self-signed certificate for 127.0.0.1 and localhost, and its key.
fn certificate(dir: &Path, name: &str) -> (PathBuf, PathBuf) {
    let (cert, key) = (
        dir.join(format!("{name}.pem")),
        dir.join(format!("{name}-key.pem")),
    );
    let o = Command::new("openssl")
        .args([
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
        ])
        .args(["-nodes", "-days", "2", "-subj", "/CN=stagecal test"])
        .args(["-addext", "subjectAltName=IP:127.0.0.1,DNS:localhost"])
        .arg("-keyout")
        .arg(&key)
        .arg("-out")
        .arg(&cert)
        .output()
        .unwrap();
    assert!(o.status.success(), "openssl req: {o:?}");
    (cert, key)
}

/// `curl` against the daemon: status, body.
fn curl(cacert: &Path, args: &[&str]) -> (u16, String) {
    let o = Command::new("curl")
        .args([
            "-sS",
            "--max-time",
            "30",
            "-w",
            "\n%{http_code}",
            "--cacert",
        ])
        .arg(cacert)
        .args(args)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let (body, code) = out.rsplit_once('\n').unwrap_or(("", "000"));
    (code.trim().parse().unwrap_or(0), body.to_string())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_listener_serves_https_only_with_its_certificate() {
    let test = "daemon::tls::the_listener_serves_https_only_with_its_certificate";
    if !tool(test, "openssl") || !tool(test, "curl") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (cert, key) = certificate(dir.path(), "cert");
    let mut cfg = config(dir.path());
    cfg.nightly.enabled = false;
    cfg.daemon.tls_cert = Some(cert.clone());
    cfg.daemon.tls_key = Some(key.clone());
    let server = start(&cfg).await;
    let base = format!("https://127.0.0.1:{}", server.addr.port());
    let token = Store::open(&cfg.daemon.data_dir)
        .unwrap()
        .add_user("op", Role::Operator, 1, "auth_token", "POST /api/v1/users")
        .unwrap()
        .expose();
    let auth = format!("Authorization: Bearer {token}");
    let cacert = cert.clone();
    let run = move |args: Vec<String>| {
        let cacert = cacert.clone();
        async move {
            tokio::task::spawn_blocking(move || {
                let a: Vec<&str> = args.iter().map(String::as_str).collect();
                curl(&cacert, &a)
            })
            .await
            .unwrap()
        }
    };
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();

    let (code, body) = run(s(&[&format!("{base}/healthz")])).await;
    assert_eq!(code, 200, "{body}");
    // The console's page, over HTTPS.
    let (code, body) = run(s(&[&format!("{base}/")])).await;
    assert_eq!(code, 200);
    assert!(body.contains("<html"), "{body}");
    // A token's POST: a session, and its event stream.
    let (code, body) = run(s(&[
        "-H", &auth, "-H", "Content-Type: application/json",
        "-d", r#"{"source": {"kind": "sim", "preset": "paper-resolution-x", "speed": 1000, "sample_rate_hz": 2048}}"#,
        &format!("{base}/api/v1/sessions"),
    ]))
    .await;
    assert_eq!(code, 201, "{body}");
    let id = serde_json::from_str::<Value>(&body).unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let (code, events) = run(s(&["-N", &format!("{base}/api/v1/sessions/{id}/events")])).await;
    assert_eq!(code, 200, "{events}");
    assert!(events.starts_with("event: session"), "{events}");
    assert!(
        events.contains("event: state"),
        "the stream ends with the state: {events}"
    );
    // Without the token, 401 over HTTPS as over HTTP.
    let (code, _) = run(s(&[
        "-H",
        "Content-Type: application/json",
        "-d",
        "{}",
        &format!("{base}/api/v1/sessions"),
    ]))
    .await;
    assert_eq!(code, 401);
    // A producer's stream over HTTPS.
    let (code, body) = run(s(&[
        "-H",
        &auth,
        "-H",
        "Content-Type: application/json",
        "-d",
        r#"{"source": {"kind": "stream"}}"#,
        &format!("{base}/api/v1/sessions"),
    ]))
    .await;
    assert_eq!(code, 201, "{body}");
    let sid = serde_json::from_str::<Value>(&body).unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let sample = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/recordings/paper-resolution-x.mcap"
    );
    let (code, body) = run(s(&[
        "-H",
        &auth,
        "-H",
        "Content-Type: application/x-mcap",
        "--data-binary",
        &format!("@{sample}"),
        &format!("{base}/api/v1/sessions/{sid}/stream"),
    ]))
    .await;
    assert_eq!(code, 200, "{body}");
    let view: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(view["state"], "finished", "{view}");
    assert!(view["progress"]["points"].as_u64() > Some(0), "{view}");

    // Nothing in clear on that port: plain HTTP gets no HTTP answer, and a client
    // that does not trust the certificate gets none either.
    let (code, _) = run(s(&[&format!(
        "http://127.0.0.1:{}/healthz",
        server.addr.port()
    )]))
    .await;
    assert_eq!(code, 0, "plain HTTP to the HTTPS listener");
    let (other, _) = certificate(dir.path(), "other");
    let o = Command::new("curl")
        .args(["-sS", "--max-time", "10", "--cacert"])
        .arg(&other)
        .arg(format!("{base}/healthz"))
        .output()
        .unwrap();
    assert!(
        !o.status.success(),
        "a certificate the client does not trust: {o:?}"
    );
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_certificate_stops_the_daemon_at_start() {
    let test = "daemon::tls::a_bad_certificate_stops_the_daemon_at_start";
    if !tool(test, "openssl") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (cert, key) = certificate(dir.path(), "a");
    let (_, other_key) = certificate(dir.path(), "b");
    let garbage = dir.path().join("garbage.pem");
    std::fs::write(&garbage, "not a PEM file\n").unwrap();
    for (c, k, want) in [
        (
            cert.clone(),
            dir.path().join("missing.pem"),
            "daemon.tls_key",
        ),
        (garbage.clone(), key.clone(), "holds no certificate"),
        (cert.clone(), garbage.clone(), "holds no private key"),
        (
            cert.clone(),
            other_key.clone(),
            "not a certificate and its key",
        ),
    ] {
        let mut cfg = config(dir.path());
        cfg.nightly.enabled = false;
        cfg.daemon.tls_cert = Some(c);
        cfg.daemon.tls_key = Some(k);
        let e = match Server::start(cfg, "127.0.0.1:0".parse().unwrap()).await {
            Ok(_) => panic!("{want}: the daemon started"),
            Err(e) => stagecal::outcome::sentence(&e),
        };
        assert!(e.contains(want), "{want}: {e}");
    }
    let text = format!("[daemon]\ntls_cert = {:?}\n", cert.display().to_string());
    let e = stagecal::config::Config::from_toml("s.toml", &text).unwrap_err();
    assert!(
        e.to_string().contains("daemon.tls_key"),
        "half a TLS configuration: {e}"
    );
}
