//! `stagecal users`: a token printed once, in its form, and its user listed; a
//! token that could not be printed takes its user back; a name taken, unknown or not
//! allowed and a role that is none are exit 2.

use crate::adversarial::bin;
use std::path::Path;
use std::process::{Output, Stdio};

fn users(config: &Path, args: &[&str]) -> Output {
    bin()
        .arg("users")
        .args(args)
        .arg("--config")
        .arg(config)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn users_are_added_once_listed_and_removed() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("stagecal.toml");
    std::fs::write(
        &config,
        format!("[daemon]\ndata_dir = {:?}\n", dir.path().join("var")),
    )
    .unwrap();
    let o = users(&config, &["list"]);
    assert!(o.status.success());
    assert!(text(&o.stdout).contains("\nno users"), "{o:?}");

    let o = users(&config, &["add", "  Ada Approver ", "--role", "approver"]);
    assert!(o.status.success(), "{o:?}");
    let token = text(&o.stdout).trim().to_string();
    assert!(
        stagecal::users::Token::parse(&token).is_some(),
        "one token on stdout: {token:?}"
    );
    assert!(text(&o.stderr).contains("shown this once"), "{o:?}");
    let store = stagecal::store::Store::open(&dir.path().join("var")).unwrap();
    let found = store
        .user_of(&stagecal::users::Token::parse(&token).unwrap())
        .unwrap()
        .unwrap();
    assert_eq!(found.name, "Ada Approver");
    assert_eq!(found.role, stagecal::users::Role::Approver);

    let o = users(&config, &["list"]);
    let listed = text(&o.stdout);
    assert!(
        listed.contains("\nAda Approver\tapprover\tadded 20"),
        "{listed}"
    );
    assert!(!listed.contains(&token[21..]), "list shows no secret");

    assert!(
        listed.starts_with(&format!(
            "users of the store in {}:\n",
            dir.path().join("var").display()
        )),
        "says which store: {listed}"
    );
    for (args, why) in [
        (
            &["add", "Ada Approver", "--role", "viewer"][..],
            "a name taken",
        ),
        (
            &["add", "ada approver", "--role", "viewer"][..],
            "a name taken in another case",
        ),
        (
            &["add", "Ada\u{200b} Approver", "--role", "viewer"][..],
            "an invisible character",
        ),
        (
            &["add", "a\u{1b}[2Jb", "--role", "viewer"][..],
            "a control character",
        ),
        (&["add", "  ", "--role", "viewer"][..], "a blank name"),
        (&["add", "root", "--role", "superuser"][..], "no such role"),
        (&["remove", "nobody"][..], "an unknown user"),
    ] {
        let o = users(&config, args);
        assert_eq!(o.status.code(), Some(2), "{why}: {o:?}");
        assert!(o.stdout.is_empty(), "{why}: nothing on stdout: {o:?}");
    }

    // A closed stdout, or /dev/null: refused before anything is added.
    let o = bin()
        .args(["users", "add", "closed", "--role", "admin", "--config"])
        .arg(&config)
        .stdout(Stdio::null())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "stdout /dev/null: {o:?}");
    let o = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!(
            "exec \"$0\" users add closed --role admin --config '{}' >&-",
            config.display()
        ))
        .arg(env!("CARGO_BIN_EXE_stagecal"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "stdout closed: {o:?}");
    assert!(
        !text(&users(&config, &["list"]).stdout).contains("closed\t"),
        "nothing added for a stdout that is closed"
    );
    // A token that cannot be delivered (stdout full) takes its user back.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = bin()
        .args(["users", "add", "lost", "--role", "admin", "--config"])
        .arg(&config)
        .stdout(Stdio::from(full))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    assert!(
        !text(&users(&config, &["list"]).stdout).contains("lost"),
        "a user whose token nobody received is not kept"
    );
    let o = users(&config, &["add", "lost", "--role", "admin"]);
    assert!(o.status.success(), "added again: {o:?}");

    assert!(users(&config, &["remove", "lost"]).status.success());
    // The last user of a daemon without auth_token goes only with --force.
    let o = users(&config, &["remove", "Ada Approver"]);
    assert_eq!(o.status.code(), Some(2), "the last user: {o:?}");
    assert!(text(&o.stderr).contains("--force"), "{o:?}");
    let o = users(&config, &["remove", "Ada Approver", "--force"]);
    assert!(o.status.success(), "{o:?}");
    assert!(text(&o.stderr).contains("no users remain"), "{o:?}");
    assert_eq!(
        store
            .user_of(&stagecal::users::Token::parse(&token).unwrap())
            .unwrap(),
        None,
        "removed: the token no longer finds anyone"
    );
}

#[test]
fn every_change_of_users_on_the_command_line_is_in_the_audit_log_and_the_store_is_private() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let var = dir.path().join("new/var");
    let config = dir.path().join("stagecal.toml");
    std::fs::write(&config, format!("[daemon]\ndata_dir = {var:?}\n")).unwrap();
    // Made under umask 000: the data directory is still its owner's only.
    let o = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!(
            "umask 000; exec \"$0\" users add 'Ada Approver' --role approver --config '{}'",
            config.display()
        ))
        .arg(env!("CARGO_BIN_EXE_stagecal"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{o:?}");
    let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode(&var), 0o700, "the data directory");
    assert_eq!(
        mode(&dir.path().join("new")),
        0o700,
        "its parent, made with it"
    );
    assert_eq!(mode(&var.join("stagecal.sqlite")), 0o600, "the store");
    // The token that could not be delivered: added, then taken back, both logged.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = bin()
        .args(["users", "add", "lost", "--role", "viewer", "--config"])
        .arg(&config)
        .stdout(Stdio::from(full))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    assert!(users(&config, &["add", "Olga", "--role", "operator"])
        .status
        .success());
    assert!(users(&config, &["remove", "Olga"]).status.success());
    // Refused changes change nothing, and log nothing.
    assert_eq!(users(&config, &["remove", "nobody"]).status.code(), Some(2));
    assert_eq!(
        users(&config, &["add", "Ada Approver", "--role", "viewer"])
            .status
            .code(),
        Some(2)
    );
    // And the store's users are those the log records.
    let o = bin()
        .args(["verify", "--store"])
        .arg(&var)
        .output()
        .unwrap();
    assert!(
        text(&o.stdout)
            .contains("the store's 1 user are those the audit log records (5 changes of users)"),
        "{o:?}"
    );
    let store = stagecal::store::Store::open(&var).unwrap();
    let log = store.audit().unwrap();
    stagecal::store::check_chain(&log).unwrap();
    // Each added user's credential is recorded by its hash (checked by verify --store).
    let seen: Vec<(String, String)> = log
        .iter()
        .map(|e| {
            let mut v: serde_json::Value = serde_json::from_str(&e.outcome).unwrap();
            if let Some(c) = v.as_object_mut().unwrap().remove("credential") {
                assert_eq!(c.as_str().unwrap().len(), 64, "{e:?}");
            }
            (e.action.clone(), v.to_string())
        })
        .collect();
    let uid = unsafe { libc::getuid() };
    assert!(
        log.iter()
            .all(|e| e.who.starts_with(&format!("command line: uid {uid}"))),
        "{log:?}"
    );
    assert_eq!(
        seen,
        [
            (
                "stagecal users add Ada Approver --role approver".to_string(),
                r#"{"role":"approver","user_added":"Ada Approver"}"#.to_string()
            ),
            (
                "stagecal users add lost --role viewer".into(),
                r#"{"role":"viewer","user_added":"lost"}"#.into()
            ),
            (
                "stagecal users add lost (its token could not be shown)".into(),
                r#"{"user_removed":"lost"}"#.into()
            ),
            (
                "stagecal users add Olga --role operator".into(),
                r#"{"role":"operator","user_added":"Olga"}"#.into()
            ),
            (
                "stagecal users remove Olga".into(),
                r#"{"user_removed":"Olga"}"#.into()
            ),
        ]
    );
}
