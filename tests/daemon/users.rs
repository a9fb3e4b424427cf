//! Users and roles on the daemon, and the sign-off of certificates:
//! - every POST and DELETE of `deploy/openapi.json` (so a new one cannot be forgotten) against
//!   every role, no token and a wrong one: 401 without a known token, 403 naming the
//!   role needed and the user's own below the operation's `x-stagecal-role`, through to
//!   the handler at or above it; the shared `auth_token` beside users acts as an admin;
//! - a draft signed by an approver is issued, with the approver's name, and never
//!   changes: signing it again, drafting its number again, a signature by someone who
//!   is no named user, a draft whose recordings changed since, all refused.

use super::*;
use stagecal::store::Store;
use stagecal::users::Role;

const SPEC: &str = include_str!("../../deploy/openapi.json");
const SHARED: &str = "shared-admin-token-0123456789";

fn with_token(token: &str) -> String {
    format!("Bearer {token}")
}

async fn post_as(
    addr: SocketAddr,
    path: &str,
    token: Option<&str>,
    media: &str,
    body: &[u8],
) -> Resp {
    send_as(addr, "POST", path, token, media, body).await
}

async fn send_as(
    addr: SocketAddr,
    method: &str,
    path: &str,
    token: Option<&str>,
    media: &str,
    body: &[u8],
) -> Resp {
    let auth = token.map(with_token);
    let mut headers = Vec::new();
    if !media.is_empty() {
        headers.push(("Content-Type", media));
    }
    if let Some(a) = &auth {
        headers.push(("Authorization", a.as_str()));
    }
    let body = (!media.is_empty()).then_some(body);
    request(addr, method, path, &headers, body).await
}

/// Each operation of the description that changes state (every method but GET, HEAD
/// and OPTIONS): its method, its path with placeholders filled, the media type of its
/// body, the role it needs.
fn mutating() -> Vec<(&'static str, String, &'static str, Role)> {
    let spec: Value = serde_json::from_str(SPEC).unwrap();
    let mut out = Vec::new();
    for (path, item) in spec["paths"].as_object().unwrap() {
        for method in ["post", "put", "patch", "delete"] {
            let Some(op) = item.get(method) else { continue };
            let role = Role::parse(op["x-stagecal-role"].as_str().unwrap()).unwrap();
            // "" for an operation without a body.
            let media = if op["requestBody"]["content"]["application/json"].is_object() {
                "application/json"
            } else if op["requestBody"].is_object() {
                "application/octet-stream"
            } else {
                ""
            };
            let path = path
                .replace("{id}", "no-such-session")
                .replace("{number}", "NO-SUCH")
                .replace("{name}", "no-such-user");
            out.push((method, path, media, role));
        }
    }
    assert!(
        out.len() >= 9,
        "the mutating operations of deploy/openapi.json: {out:?}"
    );
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_change_needs_its_role_and_every_role_gets_what_it_may() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.nightly.enabled = false;
    cfg.daemon.auth_token = Some(SHARED.into());
    let server = start(&cfg).await;
    let addr = server.addr;
    // Users added the way `stagecal users add` adds them: to the store on disk, read
    // by the running daemon at each request.
    let store = Store::open(&cfg.daemon.data_dir).unwrap();
    let tokens: Vec<(Role, String, String)> = Role::ALL
        .iter()
        .map(|r| {
            let name = format!("{r}-user");
            let t = store
                .add_user(&name, *r, 1, "auth_token", "POST /api/v1/users")
                .unwrap()
                .expose();
            (*r, name, t)
        })
        .collect();
    let removed = store
        .add_user("gone", Role::Admin, 1, "auth_token", "POST /api/v1/users")
        .unwrap()
        .expose();
    store
        .remove_user("gone", 2, "auth_token", "POST /api/v1/users")
        .unwrap();

    for (method, path, media, needed) in mutating() {
        let method = method.to_uppercase();
        let method = method.as_str();
        // A body every handler refuses after the role check (an unknown field, or not
        // MCAP), so that nothing is started whoever may.
        let body: &[u8] = if media == "application/json" {
            br#"{"no_such_field": 1}"#
        } else {
            b"not mcap"
        };
        for (token, what) in [
            (None, "no token"),
            (Some("stc_0000000000000000_0000000000000000000000000000000000000000000000000000000000000000"), "an unknown user token"),
            (Some(removed.as_str()), "a removed user's token"),
            (Some("not-the-shared-token"), "a wrong token"),
        ] {
            let r = send_as(addr, method, &path, token, media, body).await;
            assert_error(&r, 401, &format!("{method} {path} with {what}"));
        }
        for (role, name, token) in &tokens {
            let r = send_as(addr, method, &path, Some(token), media, body).await;
            let at = format!("{method} {path} as {role} (needs {needed})");
            if role.allows(needed) {
                assert!(
                    r.status != 401 && r.status != 403,
                    "{at}: {} {}",
                    r.status,
                    r.text()
                );
            } else {
                let msg = assert_error(&r, 403, &at);
                assert!(
                    msg.contains(&format!("needs the {needed} role"))
                        && msg.contains(&format!("{name} has the {role} role")),
                    "{at}: {msg}"
                );
            }
        }
        let r = send_as(addr, method, &path, Some(SHARED), media, body).await;
        assert!(
            r.status != 401 && r.status != 403,
            "{method} {path} with the shared auth_token (an admin): {} {}",
            r.status,
            r.text()
        );
    }
    // Reads need no token, with users or without.
    for path in [
        "/api/v1/sessions",
        "/api/v1/certificates",
        "/api/v1/reports",
        "/healthz",
    ] {
        assert_eq!(get(addr, path).await.status, 200, "GET {path}");
    }
    server.shutdown().await.unwrap();
}

/// A daemon with users but no `auth_token` needs a token too; one with neither takes
/// every POST (and a token sent to it changes nothing).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn users_alone_close_the_daemon_and_none_leave_it_open() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.nightly.enabled = false;
    let server = start(&cfg).await;
    let addr = server.addr;
    let body = br#"{"no_such_field": 1}"#;
    let open = post_as(addr, "/api/v1/reports", None, "application/json", body).await;
    assert_eq!(open.status, 400, "open: to the handler: {}", open.text());
    let any = post_as(
        addr,
        "/api/v1/reports",
        Some("whatever"),
        "application/json",
        body,
    )
    .await;
    assert_eq!(any.status, 400, "open, any token: {}", any.text());
    let store = Store::open(&cfg.daemon.data_dir).unwrap();
    let t = store
        .add_user("vi", Role::Viewer, 1, "auth_token", "POST /api/v1/users")
        .unwrap()
        .expose();
    let r = post_as(addr, "/api/v1/reports", None, "application/json", body).await;
    assert_error(&r, 401, "with a user, no token");
    let r = post_as(addr, "/api/v1/reports", Some(&t), "application/json", body).await;
    assert_error(&r, 403, "a viewer");
    // An admin manages users over the API: the token answered once works, a name
    // taken in any case is a 409, the last user of a daemon without auth_token stays.
    let admin = store
        .add_user("ad", Role::Admin, 1, "auth_token", "POST /api/v1/users")
        .unwrap()
        .expose();
    let j = |v: Value| serde_json::to_vec(&v).unwrap();
    let r = post_as(
        addr,
        "/api/v1/users",
        Some(&t),
        "application/json",
        &j(json!({"name": "Ops", "role": "operator"})),
    )
    .await;
    assert_error(&r, 403, "a viewer adds a user");
    let r = post_as(
        addr,
        "/api/v1/users",
        Some(&admin),
        "application/json",
        &j(json!({"name": "Ops", "role": "operator"})),
    )
    .await;
    assert_eq!(r.status, 201, "{}", r.text());
    let ops = r.json()["token"].as_str().unwrap().to_string();
    assert_eq!(r.json()["role"], "operator");
    let r = post_as(
        addr,
        "/api/v1/reports",
        Some(&ops),
        "application/json",
        body,
    )
    .await;
    assert_eq!(
        r.status,
        400,
        "the new operator's token: to the handler: {}",
        r.text()
    );
    let r = post_as(
        addr,
        "/api/v1/users",
        Some(&admin),
        "application/json",
        &j(json!({"name": "OPS", "role": "viewer"})),
    )
    .await;
    assert_error(&r, 409, "a name taken in another case");
    let r = post_as(
        addr,
        "/api/v1/users",
        Some(&admin),
        "application/json",
        &j(json!({"name": "x", "role": "root"})),
    )
    .await;
    assert_error_field(&r, 422, Some("role"), "no such role");
    let listed = get(addr, "/api/v1/users").await.json();
    assert!(
        !listed.to_string().contains("stc_"),
        "no credential listed: {listed}"
    );
    assert_eq!(listed["users"].as_array().unwrap().len(), 3, "{listed}");
    let r = send_as(addr, "DELETE", "/api/v1/users/Ops", Some(&admin), "", b"").await;
    assert_eq!(r.status, 204, "{}", r.text());
    let r = post_as(
        addr,
        "/api/v1/reports",
        Some(&ops),
        "application/json",
        body,
    )
    .await;
    assert_error(&r, 401, "a removed user's token");
    // Each change of users is an entry of its own, by the admin, beside the request's.
    let changes: Vec<(String, String, stagecal::store::UserChange)> = store
        .audit()
        .unwrap()
        .into_iter()
        .filter_map(|e| stagecal::store::users::user_change_of(&e).map(|c| (e.who, e.action, c)))
        .collect();
    assert_eq!(changes.len(), 4, "{changes:?}");
    assert!(
        matches!(&changes[2], (who, action, stagecal::store::UserChange::Added { name, role, credential })
            if who == "user ad" && action == "POST /api/v1/users" && name == "Ops"
                && role == "operator" && credential.len() == 64),
        "{changes:?}"
    );
    assert_eq!(
        changes[3],
        (
            "user ad".to_string(),
            "DELETE /api/v1/users/Ops".to_string(),
            stagecal::store::UserChange::Removed { name: "Ops".into() }
        )
    );
    store
        .remove_user("vi", 2, "auth_token", "POST /api/v1/users")
        .unwrap();
    let r = send_as(addr, "DELETE", "/api/v1/users/ad", Some(&admin), "", b"").await;
    assert_error(&r, 409, "the last user");
    store
        .remove_user("ad", 2, "auth_token", "POST /api/v1/users")
        .unwrap();
    let r = post_as(addr, "/api/v1/reports", None, "application/json", body).await;
    assert_eq!(
        r.status,
        400,
        "the last user removed: open again: {}",
        r.text()
    );
    server.shutdown().await.unwrap();
}

/// A daemon with an asset register, the shared token and users off-line made, and
/// the recording of a finished, analysed twin session run as `token`.
struct Certifying {
    dir: tempfile::TempDir,
    cfg: stagecal::config::Config,
    server: Server,
    store: Store,
}

async fn certifying() -> Certifying {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.nightly.enabled = false;
    cfg.daemon.auth_token = Some(SHARED.into());
    cfg.assets.file = Some(super::assets::register(dir.path()));
    let server = start(&cfg).await;
    let store = Store::open(&cfg.daemon.data_dir).unwrap();
    Certifying {
        dir,
        cfg,
        server,
        store,
    }
}

/// A twin session's recording, named by the register's serials, once analysed.
async fn analysed_recording(
    server: &Server,
    cfg: &stagecal::config::Config,
    token: &str,
) -> String {
    let body = json!({"source": {"kind": "sim", "preset": "paper-resolution-x", "speed": 1000, "sample_rate_hz": 2048,
        "instruments": {"input": "S-IN", "x": "S-X2", "y": "S-Y", "z": "S-Z"}}});
    let r = post_as(
        server.addr,
        "/api/v1/sessions",
        Some(token),
        "application/json",
        &serde_json::to_vec(&body).unwrap(),
    )
    .await;
    assert_eq!(r.status, 201, "{}", r.text());
    let view = wait_ended(server.addr, r.json()["id"].as_str().unwrap()).await;
    let (name, _) = recording_path(cfg, &view);
    wait_analyzed(server, &name).await;
    name
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_approver_issues_a_draft_and_an_issued_certificate_never_changes() {
    // The temporary directory lives to the end of the test.
    let Certifying {
        dir: _dir,
        cfg,
        server,
        store,
    } = certifying().await;
    let addr = server.addr;
    let op = store
        .add_user(
            "Olga Operator",
            Role::Operator,
            1,
            "auth_token",
            "POST /api/v1/users",
        )
        .unwrap()
        .expose();
    let ap = store
        .add_user(
            "Ada Approver",
            Role::Approver,
            1,
            "auth_token",
            "POST /api/v1/users",
        )
        .unwrap()
        .expose();
    let json = |v: Value| serde_json::to_vec(&v).unwrap();
    let name = analysed_recording(&server, &cfg, &op).await;

    let draft = json(json!({"recordings": [name.clone()], "number": "C/1"}));
    let r = post_as(
        addr,
        "/api/v1/certificates",
        Some(&op),
        "application/json",
        &draft,
    )
    .await;
    assert_eq!(r.status, 201, "{}", r.text());
    assert!(r.body.windows(5).any(|w| w == b"DRAFT"));
    let list = get(addr, "/api/v1/certificates").await.json();
    let c = &list["certificates"][0];
    assert_eq!(c["number"], "C/1");
    assert_eq!(c["state"], "draft");
    assert_eq!(c["drafted_by"], "Olga Operator");
    assert_eq!(c["signed_by"], Value::Null);
    let stored = get(addr, "/api/v1/certificates/C%2F1").await;
    assert_eq!(stored.status, 200);
    assert_eq!(stored.body, r.body, "the stored draft is the one answered");

    let sign = "/api/v1/certificates/C%2F1/sign";
    let role = json(json!({"signer_role": "Head of laboratory"}));
    let r = post_as(addr, sign, Some(&op), "application/json", &role).await;
    let msg = assert_error(&r, 403, "an operator signs");
    assert!(msg.contains("needs the approver role"), "{msg}");
    let r = post_as(addr, sign, Some(SHARED), "application/json", &role).await;
    let msg = assert_error(&r, 403, "the shared token signs");
    assert!(msg.contains("names no person"), "{msg}");
    for (bad, field) in [
        (json!({"signer_role": ""}), Some("signer_role")),
        (json!({"signer_role": "a\u{7}b"}), Some("signer_role")),
        (json!({"signer_role": "x".repeat(101)}), Some("signer_role")),
        (json!({"role": "x"}), Some("role")),
    ] {
        let r = post_as(
            addr,
            sign,
            Some(&ap),
            "application/json",
            &json(bad.clone()),
        )
        .await;
        assert_error_field(&r, 422, field, &format!("sign with {bad}"));
    }
    assert_error(
        &post_as(
            addr,
            "/api/v1/certificates/NOPE/sign",
            Some(&ap),
            "application/json",
            &role,
        )
        .await,
        404,
        "sign an unknown number",
    );

    // A draft whose recording is not what it was drafted of is not signed.
    let tampered = store
        .certificate("C/1")
        .unwrap()
        .unwrap()
        .recordings
        .replacen("\"sha256\":\"", "\"sha256\":\"0", 1);
    let mut row = store.certificate("C/1").unwrap().unwrap();
    let honest = row.recordings.clone();
    row.recordings = tampered;
    store.put_draft(&row).unwrap();
    let r = post_as(addr, sign, Some(&ap), "application/json", &role).await;
    let msg = assert_error(&r, 409, "a recording changed since the draft");
    assert!(msg.contains("has changed since it was drafted"), "{msg}");
    row.recordings = honest;
    store.put_draft(&row).unwrap();

    // The signer names the draft they read: one drafted again since is not signed.
    let read = get(addr, "/api/v1/certificates").await.json()["certificates"][0]["pdf_sha256"]
        .as_str()
        .unwrap()
        .to_string();
    let stale = json(json!({"signer_role": "Head of laboratory", "draft_sha256": "0".repeat(64)}));
    let r = post_as(addr, sign, Some(&ap), "application/json", &stale).await;
    let msg = assert_error(&r, 409, "a draft other than the one read");
    assert!(msg.contains("is not the one named or read"), "{msg}");
    // A number that differs only in case is the same number.
    let r = post_as(
        addr,
        "/api/v1/certificates",
        Some(&op),
        "application/json",
        &json(json!({"recordings": [name.clone()], "number": "c/1"})),
    )
    .await;
    let msg = assert_error(&r, 409, "a number in another case");
    assert!(msg.contains("only in case"), "{msg}");
    let role = json(json!({"signer_role": "Head of laboratory", "draft_sha256": read}));
    let r = post_as(addr, sign, Some(&ap), "application/json", &role).await;
    assert_eq!(r.status, 200, "{}", r.text());
    let issued = r.body.clone();
    assert!(
        !issued.windows(5).any(|w| w == b"DRAFT"),
        "issued: no DRAFT"
    );
    let facts = stagecal::certificate::verify::read_pdf(&issued)
        .unwrap()
        .facts_json;
    let facts: Value = serde_json::from_slice(&facts).unwrap();
    let text = facts.to_string();
    assert!(
        text.contains("Ada Approver") && text.contains("Head of laboratory"),
        "the signer and role in certificate.json: {text}"
    );
    let today = chrono::Local::now().date_naive().to_string();
    assert!(text.contains(&today), "issued today: {text}");
    let c = &get(addr, "/api/v1/certificates").await.json()["certificates"][0];
    assert_eq!(c["state"], "issued");
    assert_eq!(c["signed_by"], "Ada Approver");
    assert_eq!(c["signer_role"], "Head of laboratory");
    use sha2::Digest;
    assert_eq!(
        c["pdf_sha256"],
        stagecal::certificate::hex(&sha2::Sha256::digest(&issued))
    );

    // Issued: nothing changes it.
    let r = post_as(addr, sign, Some(&ap), "application/json", &role).await;
    assert_error(&r, 409, "signed again");
    let r = post_as(
        addr,
        "/api/v1/certificates",
        Some(&op),
        "application/json",
        &draft,
    )
    .await;
    let msg = assert_error(&r, 409, "its number drafted again");
    assert!(msg.contains("never changes"), "{msg}");
    assert_eq!(get(addr, "/api/v1/certificates/C%2F1").await.body, issued);

    // A correction names the issued one; it cannot name a draft, nothing, or itself.
    for (replaces, why) in [("NOPE", "an unknown number"), ("C-2", "itself")] {
        let body =
            json(json!({"recordings": [name.clone()], "number": "C-2", "replaces": replaces}));
        let r = post_as(
            addr,
            "/api/v1/certificates",
            Some(&op),
            "application/json",
            &body,
        )
        .await;
        assert_error_field(&r, 422, Some("replaces"), &format!("replaces {why}"));
    }
    let body = json(json!({"recordings": [name.clone()], "number": "C-2", "replaces": "C/1"}));
    let r = post_as(
        addr,
        "/api/v1/certificates",
        Some(&op),
        "application/json",
        &body,
    )
    .await;
    assert_eq!(r.status, 201, "{}", r.text());
    let body = json(json!({"recordings": [name.clone()], "number": "C-3", "replaces": "C-2"}));
    let r = post_as(
        addr,
        "/api/v1/certificates",
        Some(&op),
        "application/json",
        &body,
    )
    .await;
    assert_error_field(&r, 422, Some("replaces"), "replaces a draft");
    // No body signs as `Approver`.
    let r = post_as(
        addr,
        "/api/v1/certificates/C-2/sign",
        Some(&ap),
        "application/json",
        b"",
    )
    .await;
    assert_eq!(r.status, 200, "{}", r.text());
    let c = store.certificate("C-2").unwrap().unwrap();
    assert_eq!(c.signed.unwrap().role, "Approver");
    assert_eq!(c.replaces.as_deref(), Some("C/1"));
    // Every POST is in the audit log, who and what, and the log chains; each issue is
    // recorded with its PDF's SHA-256.
    let log = store.audit().unwrap();
    stagecal::store::check_chain(&log).unwrap();
    assert!(
        log.iter().any(|e| e.who == "refused: user Olga Operator"
            && e.action == "POST /api/v1/certificates/C%2F1/sign"
            && e.outcome == "403"),
        "{log:?}"
    );
    let issues: Vec<_> = log
        .iter()
        .filter_map(stagecal::store::audit::issue_of)
        .collect();
    assert!(
        issues.iter().any(|i| i.number == "C/1"
            && i.signed_by == "Ada Approver"
            && i.signer_role == "Head of laboratory"),
        "{log:?}"
    );
    // A token pasted into a path is not kept in the log.
    let r = post_as(
        addr,
        &format!("/api/v1/sessions/{ap}/stop"),
        Some(&ap),
        "",
        b"",
    )
    .await;
    assert_eq!(r.status, 404, "{}", r.text());
    let last = store.audit().unwrap().pop().unwrap();
    assert_eq!(last.action, "POST /api/v1/sessions/stc_<token>/stop");
    assert!(
        log.iter()
            .any(|e| e.who == "auth_token" && e.outcome == "403"),
        "{log:?}"
    );
    assert!(
        log.iter()
            .all(|e| !e.who.contains("stc_") && !e.outcome.contains("stc_")),
        "no token in the log"
    );
    // A PDF changed in the store is not served as the certificate.
    let conn = rusqlite::Connection::open(cfg.daemon.data_dir.join("stagecal.sqlite")).unwrap();
    conn.execute_batch("DROP TRIGGER certificates_issued_never_change; UPDATE certificates SET pdf = x'00' WHERE number = 'C-2'").unwrap();
    let r = get(addr, "/api/v1/certificates/C-2").await;
    let msg = assert_error(&r, 500, "a PDF changed in the store");
    assert!(
        msg.contains("does not have the SHA-256 stored with it"),
        "{msg}"
    );
    server.shutdown().await.unwrap();
}

/// `stagecal verify --store DATA_DIR --config FILE` on what a daemon left: a session's
/// run and a certificate drafted and signed of it. Intact, every check holds (the
/// certificate names the run's revision, the recording has the SHA-256 it states, the
/// run analysed again gives its revision byte for byte); then each way of changing
/// the record after the fact is found and named, exit 4.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn verify_store_holds_runs_and_certificates_to_their_recordings() {
    let Certifying {
        dir,
        cfg,
        server,
        store,
    } = certifying().await;
    let addr = server.addr;
    let ap = store
        .add_user(
            "Ada Approver",
            Role::Approver,
            1,
            "auth_token",
            "POST /api/v1/users",
        )
        .unwrap()
        .expose();
    let json = |v: Value| serde_json::to_vec(&v).unwrap();
    let name = analysed_recording(&server, &cfg, SHARED).await;
    let draft = json(json!({"recordings": [name.clone()], "number": "C-9"}));
    let r = post_as(
        addr,
        "/api/v1/certificates",
        Some(SHARED),
        "application/json",
        &draft,
    )
    .await;
    assert_eq!(r.status, 201, "{}", r.text());
    let r = post_as(addr, "/api/v1/certificates/C-9/sign", Some(&ap), "", b"").await;
    assert_eq!(r.status, 200, "{}", r.text());
    // Drafting and signing analysed the recording again: the same report, the same
    // revision, the one the certificate names.
    let revs = store.run_revisions(&name).unwrap();
    assert_eq!(revs.len(), 1, "{revs:?}");
    let list = get(addr, "/api/v1/certificates").await.json();
    assert_eq!(
        list["certificates"][0]["recordings"][0]["revision"], 1,
        "{list}"
    );
    let pdf = get(addr, "/api/v1/certificates/C-9").await.body;
    let facts = stagecal::certificate::verify::read_pdf(&pdf)
        .unwrap()
        .facts_json;
    let facts: stagecal::certificate::Facts = serde_json::from_slice(&facts).unwrap();
    assert_eq!(facts.recordings[0].revision, Some(1));
    // A kept analysis is served by its analyzed_ns; one not kept is a 404 listing them.
    let at = revs[0].analyzed_ns;
    let r = get(
        addr,
        &format!("/api/v1/recordings/{name}/report?revision={at}"),
    )
    .await;
    assert_eq!(r.status, 200, "{}", r.text());
    let r = get(
        addr,
        &format!("/api/v1/recordings/{name}/report?revision=1"),
    )
    .await;
    assert_eq!(r.status, 404, "{}", r.text());
    assert!(
        r.text().contains(&format!(
            "its analyses kept (analyzed_ns): {at} (revision 1)"
        )),
        "{}",
        r.text()
    );
    server.shutdown().await.unwrap();
    drop(store);

    let toml_of = |c: &stagecal::config::Config, to: &std::path::Path| {
        std::fs::write(to, toml::to_string(c).unwrap()).unwrap();
        to.to_path_buf()
    };
    let verify_with = |data: &std::path::Path, config: Option<&std::path::Path>, more: &[&str]| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"));
        c.args(["verify", "--store"]).arg(data);
        if let Some(f) = config {
            c.arg("--config").arg(f);
        }
        let o = c.args(more).output().unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr),
        )
    };
    let verify =
        |data: &std::path::Path, config: Option<&std::path::Path>| verify_with(data, config, &[]);
    let file = toml_of(&cfg, &dir.path().join("stagecal.toml"));
    let (code, out) = verify(&cfg.daemon.data_dir, Some(&file));
    assert_eq!(code, Some(3), "not all was checked: {out}");
    // Without --expect a cut log's end cannot be seen: said, not passed over.
    assert!(
        out.contains("all that was checked holds (1 not checked, above)"),
        "{out}"
    );
    let newest = crate::common::newest_audit_hash(&out);
    let expect = ["--expect", newest.as_str()];
    let verify_expect =
        |data: &std::path::Path, config: &std::path::Path| verify_with(data, Some(config), &expect);
    let (code, out) = verify_expect(&cfg.daemon.data_dir, &file);
    assert_eq!(code, Some(0), "{out}");
    for want in [
        format!("{name}: its analysis revision is as the audit log records it"),
        format!("{name}: its stored figures are its report's"),
        format!("certificate C-9: rests on revision 1 of {name}, which the store holds"),
        format!("certificate C-9: {name} has the SHA-256 it states"),
        format!("{name}: the stored run is its newest analysis revision, 1"),
        format!("{name}: analysed again from the recording (with the capture settings it was made with), it gives revision 1"),
        format!("certificate C-9: {name} analysed again with the certificate's capture settings gives revision 1"),
        "certificate C-9: its row states the number, recordings, revisions, signer and replaced certificate its PDF does".to_string(),
        "all holds".to_string(),
    ] {
        assert!(out.contains(&want), "{want:?} not in {out}");
    }
    assert!(!out.contains("not checked"), "{out}");
    // Without the daemon's configuration, what needs the recordings is said unchecked,
    // and the verdict says it covers only the rest.
    let (code, out) = verify(&cfg.daemon.data_dir, None);
    assert_eq!(code, Some(3), "{out}");
    assert!(
        out.contains("not checked") && out.contains("--config"),
        "{out}"
    );
    assert!(
        out.contains("all that was checked holds (2 not checked, above)"),
        "{out}"
    );

    // A copy of the daemon's data directory in `root`, and a connection to its store
    // with the guards dropped, as a hand with sqlite3 would.
    let unguarded_copy = |root: &std::path::Path| {
        let data = root.join("var");
        std::fs::create_dir_all(&data).unwrap();
        for f in std::fs::read_dir(&cfg.daemon.data_dir).unwrap() {
            let f = f.unwrap();
            if f.file_type().unwrap().is_file() {
                std::fs::copy(f.path(), data.join(f.file_name())).unwrap();
            }
        }
        let c = rusqlite::Connection::open(data.join("stagecal.sqlite")).unwrap();
        for g in stagecal::store::migrations::GUARDS {
            c.execute_batch(&format!("DROP TRIGGER {};", g.name))
                .unwrap();
        }
        (data, c)
    };
    // Each change on a copy: the store (its guards dropped, as a hand with sqlite3
    // would) and, for the recording, the recordings directory.
    let ratio = "json_set(report_json, '$.ratio.slope', 0.5)";
    for (case, sql, flip, want) in [
        (
            "a figure of the stored run",
            format!("UPDATE runs SET report_json = {ratio}"),
            false,
            format!("{name}: the stored run is not its newest analysis revision 1: at ratio.slope"),
        ),
        (
            "the run and its revision alike",
            format!("UPDATE runs SET report_json = {ratio}; UPDATE run_revisions SET report_json = {ratio}"),
            false,
            format!("{name}: analysed again from the recording (with the capture settings it was made with), it does not give revision 1: at ratio.slope"),
        ),
        (
            "the revision deleted",
            "DELETE FROM run_revisions".to_string(),
            false,
            format!("certificate C-9: rests on revision 1 of {name}, which the store does not hold (deleted)"),
        ),
        (
            "a byte of the recording",
            String::new(),
            true,
            format!("certificate C-9: {name} has SHA-256 "),
        ),
        (
            // A later analysis kept as revision 2 (the run), and the first, which the
            // certificate rests on, edited.
            "an older revision",
            format!("INSERT INTO run_revisions (recording, revision, analyzed_ns, report_json)
                     SELECT recording, 2, analyzed_ns + 1, report_json FROM run_revisions WHERE revision = 1;
                     UPDATE run_revisions SET report_json = {ratio} WHERE revision = 1"),
            false,
            format!("certificate C-9: {name} analysed again with the certificate's capture settings does not give revision 1: at ratio.slope"),
        ),
        (
            "the stored run deleted",
            "DELETE FROM runs".to_string(),
            false,
            format!("{name}: has 1 analysis revision and no stored run (deleted)"),
        ),
        (
            "the revision the row states",
            "UPDATE certificates SET recordings = replace(recordings, '\"revision\":1', '\"revision\":2')".to_string(),
            false,
            "certificate C-9: its row does not state what its PDF does, which says recordings".to_string(),
        ),
        (
            "the time of signing",
            "UPDATE certificates SET signed_ns = signed_ns + 1".to_string(),
            false,
            "certificate C-9: the store says PDF".to_string(),
        ),
        (
            "a revision alone",
            format!("UPDATE run_revisions SET report_json = {ratio}"),
            false,
            format!("{name}: revision 1 is not what entry"),
        ),
        (
            "a revision renumbered",
            "UPDATE run_revisions SET revision = 2".to_string(),
            false,
            format!("{name}: the audit log records its revision 1 at entry"),
        ),
        (
            "a revision retimed",
            "UPDATE run_revisions SET analyzed_ns = analyzed_ns + 1".to_string(),
            false,
            format!("{name}: revision 1 is not what entry"),
        ),
        (
            "the recording a report names",
            "UPDATE runs SET report_json = json_set(report_json, '$.recording', '/forged/other.mcap');
             UPDATE run_revisions SET report_json = json_set(report_json, '$.recording', '/forged/other.mcap')".to_string(),
            false,
            format!("{name}: revision 1 is not what entry"),
        ),
        (
            "the capture settings a revision was made with",
            "UPDATE run_revisions SET capture_json = json_set(capture_json, '$.window_s', 0.2)".to_string(),
            false,
            format!("{name}: revision 1 is not what entry"),
        ),
        (
            "the software a revision names",
            "UPDATE run_revisions SET software = 'stagecal 0.0.1'".to_string(),
            false,
            "software stagecal 0.0.1 (recorded: stagecal ".to_string(),
        ),
        (
            // No stagecal before the first to name its version can have made it.
            "a revision said to be of an older version, and edited",
            format!("UPDATE runs SET report_json = {ratio};
                     UPDATE run_revisions SET report_json = {ratio}, software = 'stagecal 0.0.1'"),
            false,
            format!("{name}: analysed again from the recording (with the capture settings it was made with), it does not give revision 1 (at ratio.slope"),
        ),
        (
            "a revision said to be of no version, and edited",
            format!("UPDATE runs SET report_json = {ratio};
                     UPDATE run_revisions SET report_json = {ratio}, software = 'totally not a version'"),
            false,
            "which is no stagecal version".to_string(),
        ),
        (
            // A newer version's analysis is not one this version can check: said so.
            "a revision said to be of a newer version, and edited",
            format!("UPDATE runs SET report_json = {ratio};
                     UPDATE run_revisions SET report_json = {ratio}, software = 'stagecal 99.0.0'"),
            false,
            format!("{name}: revision 1: it was made by stagecal 99.0.0, newer than this {0}, and {0} analyses the recording otherwise (at ratio.slope",
                stagecal::store::revisions::software()),
        ),
        (
            "a key no report has, in the run and its revision",
            "UPDATE runs SET report_json = json_set(report_json, '$.verdict', 'PASS');
             UPDATE run_revisions SET report_json = json_set(report_json, '$.verdict', 'PASS')".to_string(),
            false,
            format!("{name}: analysed again from the recording (with the capture settings it was made with), it does not give revision 1: at verdict"),
        ),
        (
            "a revision that repeats the one before",
            "INSERT INTO run_revisions SELECT recording, 2, analyzed_ns + 1, report_json, capture_json, software FROM run_revisions".to_string(),
            false,
            format!("{name}: its revision 2 repeats revision 1's report"),
        ),
        (
            "capture settings in another form",
            "UPDATE run_revisions SET capture_json = '[]'".to_string(),
            false,
            "are not the capture settings as stagecal writes them".to_string(),
        ),
        (
            "a user put in by hand",
            "INSERT INTO users (name, role, token_id, salt, digest, created_ns)
                 SELECT 'Mallory', 'admin', token_id || 'x', salt, digest, created_ns FROM users WHERE name = 'Ada Approver'".to_string(),
            false,
            "user \"Mallory\" (admin) is in the store, and the audit log records no adding of them".to_string(),
        ),
        (
            "a user's role raised by hand",
            "UPDATE users SET role = 'admin' WHERE name = 'Ada Approver'".to_string(),
            false,
            "user \"Ada Approver\" has the admin role in the store, and the approver role".to_string(),
        ),
        (
            "a user's token swapped by hand",
            "UPDATE users SET salt = '00' || substr(salt, 3) WHERE name = 'Ada Approver'".to_string(),
            false,
            "user \"Ada Approver\": their token is not the one the audit log's entry".to_string(),
        ),
        (
            "a user's time of adding changed by hand",
            "UPDATE users SET created_ns = created_ns + 1 WHERE name = 'Ada Approver'".to_string(),
            false,
            "user \"Ada Approver\" was added at 1 ns as the audit log's entry 1 records, and the store says 2 ns".to_string(),
        ),
        (
            "a user removed by hand",
            "DELETE FROM users WHERE name = 'Ada Approver'".to_string(),
            false,
            "user \"Ada Approver\" was added at the audit log's entry 1 and never removed, and the store holds no such user".to_string(),
        ),
        (
            "the size of the recording analysed",
            "UPDATE runs SET file_size = file_size + 1".to_string(),
            false,
            format!("{name}: its stored run was analysed from a recording of"),
        ),
        (
            "a figure column of the stored run",
            "UPDATE runs SET ratio = 0.5".to_string(),
            false,
            format!("{name}: its stored figures are not its report's"),
        ),
        (
            "an issued certificate copied under another number",
            "INSERT INTO certificates SELECT 'C-10', state, request, recordings, replaces, drafted_by, drafted_ns,
                 signed_by, signer_role, signed_ns, pdf, pdf_sha256 FROM certificates WHERE number = 'C-9'".to_string(),
            false,
            "certificate C-10: its row does not state what its PDF does, which says number \"C-9\"".to_string(),
        ),
    ] {
        let root = dir.path().join(case.replace(' ', "-"));
        let (data, c) = unguarded_copy(&root);
        c.execute_batch(&sql).unwrap();
        drop(c);
        let mut copy = cfg.clone();
        if flip {
            copy.daemon.recordings_dir = root.join("recordings");
            std::fs::create_dir_all(&copy.daemon.recordings_dir).unwrap();
            let mut bytes = std::fs::read(cfg.daemon.recordings_dir.join(&name)).unwrap();
            let at = bytes.len() / 2;
            bytes[at] ^= 0x01;
            std::fs::write(copy.daemon.recordings_dir.join(&name), bytes).unwrap();
        }
        let file = toml_of(&copy, &root.join("stagecal.toml"));
        let (code, out) = verify_expect(&data, &file);
        assert_eq!(code, Some(4), "{case}: {out}");
        assert!(out.contains(&want), "{case}: {want:?} not in {out}");
        assert!(out.contains("NOT VERIFIED"), "{case}: {out}");
    }
    // A revision forged whole and appended, its record chained after the hash kept (a
    // chain without a key cannot refuse that): what it names is checked all the same.
    for (case, software, edit, want) in [
        (
            "an older version named",
            "stagecal 0.0.9",
            "json_set(report_json, '$.ratio.slope', 0.5)",
            "it names stagecal 0.0.9, older than stagecal 0.1.0".to_string(),
        ),
        (
            "a key no report has",
            "",
            "json_set(report_json, '$.verdict', 'PASS')",
            "it does not give revision 2: at verdict".to_string(),
        ),
        (
            "the same report again",
            "",
            "report_json",
            format!("{name}: its revision 2 repeats revision 1's report"),
        ),
        (
            "the same report in another key order",
            "",
            "json_set(json_remove(report_json, '$.recording'), '$.recording', json_extract(report_json, '$.recording'))",
            format!("{name}: its revision 2 repeats revision 1's report"),
        ),
        (
            "this version's number with leading zeros",
            "stagecal 0.1.00",
            "json_set(report_json, '$.ratio.slope', 0.5)",
            "which is no stagecal version".to_string(),
        ),
        (
            "this version's number with a build suffix",
            "stagecal 0.1.0+local",
            "json_set(report_json, '$.ratio.slope', 0.5)",
            "this version's number written otherwise".to_string(),
        ),
        (
            "a newer version named",
            "stagecal 9.9.9",
            "json_set(report_json, '$.ratio.slope', 0.5)",
            "it was made by stagecal 9.9.9, newer than this stagecal".to_string(),
        ),
    ] {
        let root = dir
            .path()
            .join(format!("forged-{}", case.replace(' ', "-")));
        let (data, c) = unguarded_copy(&root);
        let software = if software.is_empty() {
            "software".to_string()
        } else {
            format!("'{software}'")
        };
        c.execute_batch(&format!(
            "INSERT INTO run_revisions SELECT recording, 2, analyzed_ns + 1, {edit}, capture_json, {software} FROM run_revisions;
             UPDATE runs SET report_json = (SELECT report_json FROM run_revisions WHERE revision = 2), analyzed_ns = analyzed_ns + 1"
        ))
        .unwrap();
        drop(c);
        // The forger's own record of it, chained as stagecal chains it (opening the
        // store puts the guards back, as a careful forger would).
        let forged = Store::open(&data).unwrap();
        let rev = forged.run_revisions(&name).unwrap().pop().unwrap();
        forged
            .append_audit(
                rev.analyzed_ns,
                "stagecal",
                "analysis revision",
                &stagecal::store::revisions::recorded(&stagecal::store::Recorded::of(&rev)),
            )
            .unwrap();
        drop(forged);
        let file = toml_of(&cfg, &root.join("stagecal.toml"));
        let (code, out) = verify_expect(&data, &file);
        // A version this one cannot check for: not checked (the figures the forger
        // left are found all the same), and never exit 0.
        let unverifiable = case == "a newer version named";
        assert_eq!(code, Some(4), "{case}: {out}");
        assert!(out.contains(&want), "{case}: {want:?} not in {out}");
        assert!(!out.ends_with("all holds\n"), "{case}: {out}");
        assert!(unverifiable || !out.contains("holds ("), "{case}: {out}");
    }
    // A user put in by hand with an entry forged and chained after the hash kept:
    // who it names must be one who could add users then.
    for (case, who, want) in [
        (
            "a refused caller",
            "refused: no token",
            "who could not add users then",
        ),
        (
            "a user who is none",
            "user nobody",
            "who could not add users then",
        ),
        (
            "anyone, on a daemon with users",
            "anyone",
            "who could not add users then",
        ),
    ] {
        let root = dir
            .path()
            .join(format!("forged-user-{}", case.replace(' ', "-")));
        let (data, c) = unguarded_copy(&root);
        c.execute_batch(
            "INSERT INTO users (name, role, token_id, salt, digest, created_ns)
                 SELECT 'Mallory', 'admin', token_id || 'x', salt, digest, 77 FROM users WHERE name = 'Ada Approver'",
        )
        .unwrap();
        let (id, salt, digest): (String, String, String) = c
            .query_row(
                "SELECT token_id, salt, digest FROM users WHERE name = 'Mallory'",
                [],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .unwrap();
        drop(c);
        let forged = Store::open(&data).unwrap();
        let outcome = json!({
            "user_added": "Mallory",
            "role": "admin",
            "credential": stagecal::store::users::credential_hash(&id, &salt, &digest),
        })
        .to_string();
        forged
            .append_audit(77, who, "POST /api/v1/users", &outcome)
            .unwrap();
        drop(forged);
        let file = toml_of(&cfg, &root.join("stagecal.toml"));
        let (code, out) = verify_expect(&data, &file);
        assert_eq!(code, Some(4), "{case}: {out}");
        assert!(out.contains(want), "{case}: {want:?} not in {out}");
    }
    // The recordings moved elsewhere, unchanged: the analyses name the recording by
    // its file name, so nothing differs.
    let mut moved = cfg.clone();
    moved.daemon.recordings_dir = dir.path().join("elsewhere").join("recordings");
    std::fs::create_dir_all(&moved.daemon.recordings_dir).unwrap();
    std::fs::copy(
        cfg.daemon.recordings_dir.join(&name),
        moved.daemon.recordings_dir.join(&name),
    )
    .unwrap();
    let file = toml_of(&moved, &dir.path().join("moved.toml"));
    let (code, out) = verify_expect(&cfg.daemon.data_dir, &file);
    assert_eq!(code, Some(0), "{out}");
    assert!(out.ends_with("all holds\n"), "{out}");
    // The daemon's `[capture]` changed since: each revision is analysed again with the
    // settings it was made with, so nothing differs, though the new settings analyse
    // the recording otherwise.
    let mut recaptured = cfg.clone();
    recaptured.capture.window_s = 0.2;
    let stored = Store::open(&cfg.daemon.data_dir)
        .unwrap()
        .run_revisions(&name)
        .unwrap();
    let made: stagecal::align::CaptureConfig =
        serde_json::from_str(stored[0].capture_json.as_deref().unwrap()).unwrap();
    assert_eq!(made, cfg.capture);
    assert_eq!(
        stored[0].software,
        Some(stagecal::store::revisions::software())
    );
    let otherwise = stagecal::pipeline::replay::replay_file(
        &cfg.daemon.recordings_dir.join(&name),
        &recaptured.capture,
        &|_| {},
    )
    .unwrap();
    assert_ne!(
        otherwise.stats.ratio.slope,
        serde_json::from_str::<stagecal::report::RunReport>(&stored[0].report_json)
            .unwrap()
            .stats
            .ratio
            .slope
    );
    let file = toml_of(&recaptured, &dir.path().join("recaptured.toml"));
    let (code, out) = verify_expect(&cfg.daemon.data_dir, &file);
    assert_eq!(code, Some(0), "{out}");
    assert!(
        out.contains(&format!(
            "{name}: analysed again from the recording (with the capture settings it was made with), it gives revision 1"
        )),
        "{out}"
    );
    assert!(out.ends_with("all holds\n"), "{out}");
    // A configuration whose recordings directory is not there is not this daemon's.
    let mut gone = cfg.clone();
    gone.daemon.recordings_dir = dir.path().join("no-such-dir");
    let file = toml_of(&gone, &dir.path().join("gone.toml"));
    let (code, out) = verify_expect(&cfg.daemon.data_dir, &file);
    assert_eq!(code, Some(2), "{out}");
    assert!(out.contains("is not a directory"), "{out}");
}

/// The audit entries of `action`, as the store holds them now.
fn logged(store: &Store, action: &str) -> Vec<stagecal::store::AuditEntry> {
    store
        .audit()
        .unwrap()
        .into_iter()
        .filter(|e| e.action == action)
        .collect()
}

/// Waits (up to 60 s) until `action` has `n` audit entries; returns them.
async fn logged_at_least(
    store: &Store,
    action: &str,
    n: usize,
) -> Vec<stagecal::store::AuditEntry> {
    for _ in 0..600 {
        let found = logged(store, action);
        if found.len() >= n {
            return found;
        }
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    panic!(
        "{action}: {n} audit entries not written within 60 s: {:?}",
        logged(store, action)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_change_is_logged_though_its_client_leaves_or_the_timeout_answers_first() {
    use tokio::io::AsyncWriteExt;
    // A report that takes seconds (three recordings analysed), asked of a daemon whose
    // requests time out after 0.1 s. Every mutating route passes the same layer
    // (`every_change_needs_its_role_and_every_role_gets_what_it_may` finds each behind
    // it), so one slow route stands for them all.
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.daemon.auth_token = Some(SHARED.into());
    cfg.daemon.request_timeout_s = 0.1;
    cfg.nightly.out_dir = dir.path().join("reports");
    std::fs::create_dir_all(&cfg.daemon.recordings_dir).unwrap();
    for f in ["paper-x.mcap", "paper-y.mcap", "paper-resolution-x.mcap"] {
        std::fs::copy(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("recordings")
                .join(f),
            cfg.daemon.recordings_dir.join(f),
        )
        .unwrap();
    }
    let server = start(&cfg).await;
    let store = Store::open(&cfg.daemon.data_dir).unwrap();
    let action = "POST /api/v1/reports";
    // The timeout answers first: the client gets its 503, the report is still made,
    // and the log says so with its 201.
    let r = post_as(server.addr, "/api/v1/reports", Some(SHARED), "", b"").await;
    assert_eq!(r.status, 503, "{}", r.text());
    assert!(r.text().contains("request_timeout_s = 0.1"), "{}", r.text());
    let found = logged_at_least(&store, action, 1).await;
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(found[0].outcome.starts_with("201"), "{found:?}");
    let made = std::fs::read_dir(&cfg.nightly.out_dir).unwrap().count();
    assert!(
        made > 0,
        "the report logged as made is not in {}",
        cfg.nightly.out_dir.display()
    );
    // The client leaves while the report is being made: made and logged all the same.
    // (Each report analyses the recordings again: the first stored their runs, so
    // a new file makes this one slow as well.)
    std::fs::copy(
        cfg.daemon.recordings_dir.join("paper-x.mcap"),
        cfg.daemon.recordings_dir.join("paper-x-again.mcap"),
    )
    .unwrap();
    let mut s = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    let head = format!(
        "POST /api/v1/reports HTTP/1.1\r\nHost: {}\r\nAuthorization: Bearer {SHARED}\r\nContent-Length: 0\r\n\r\n",
        server.addr
    );
    s.write_all(head.as_bytes()).await.unwrap();
    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    drop(s);
    let found = logged_at_least(&store, action, 2).await;
    assert_eq!(found.len(), 2, "{found:?}");
    assert!(found[1].outcome.starts_with("201"), "{found:?}");
    // A body that never comes: the timeout's 503, and it is logged. One declared past
    // max_body_bytes: 413 at once, without waiting for it, logged.
    let sessions = "POST /api/v1/sessions";
    let mut stalled = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    stalled
        .write_all(
            format!(
                "{sessions} HTTP/1.1\r\nHost: {}\r\nAuthorization: Bearer {SHARED}\r\n\
                 Content-Type: application/json\r\nContent-Length: 100\r\n\r\n{{\"source\":",
                server.addr
            )
            .as_bytes(),
        )
        .await
        .unwrap();
    let found = logged_at_least(&store, sessions, 1).await;
    assert!(found[0].outcome.starts_with("503"), "{found:?}");
    drop(stalled);
    let mut huge = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    huge.write_all(
        format!(
            "{sessions} HTTP/1.1\r\nHost: {}\r\nAuthorization: Bearer {SHARED}\r\nConnection: close\r\n\
             Content-Type: application/json\r\nContent-Length: 1000000000\r\n\r\n",
            server.addr
        )
        .as_bytes(),
    )
    .await
    .unwrap();
    let mut answer = Vec::new();
    // Well within the 0.1 s timeout's answer being the only one: a 503 would say so.
    tokio::time::timeout(
        std::time::Duration::from_secs(10),
        tokio::io::AsyncReadExt::read_to_end(&mut huge, &mut answer),
    )
    .await
    .unwrap()
    .unwrap();
    let answer = String::from_utf8_lossy(&answer);
    assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
    assert!(answer.contains("max_body_bytes"), "{answer}");
    let found = logged_at_least(&store, sessions, 2).await;
    assert!(found[1].outcome.starts_with("413"), "{found:?}");
    server.shutdown().await.unwrap();
    // Stopped, the database file alone holds the log (a copy made without its WAL).
    let copy = tempfile::tempdir().unwrap();
    std::fs::copy(
        cfg.daemon.data_dir.join("stagecal.sqlite"),
        copy.path().join("stagecal.sqlite"),
    )
    .unwrap();
    let alone = Store::open(copy.path()).unwrap();
    assert_eq!(alone.audit().unwrap(), store.audit().unwrap());
}
