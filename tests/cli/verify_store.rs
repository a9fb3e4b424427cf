//! `stagecal verify --store DIR`: the audit log's hash chain and the issued
//! certificates of a daemon's store, broken each way a hand with `sqlite3` can break
//! them (an entry edited, deleted, moved; an issued PDF edited, its row deleted or put
//! back to draft, its signer rewritten; the log cut after a kept hash), each found and
//! named, exit 4; an intact store exit 0.

use crate::adversarial::bin;
use stagecal::store::{CertificateRow, Signature, Store};
use std::path::Path;

/// A store as a daemon leaves it: three requests logged and a certificate issued (the
/// issue logged in the same transaction, entry 4), a certificate `stagecal certificate`
/// made of a twin recording (one made outside a store: it names no revision).
fn store(dir: &Path) {
    let s = Store::open(dir).unwrap();
    for (i, who) in ["user op", "user op", "user ap"].iter().enumerate() {
        s.append_audit(i as u64 + 1, who, "POST /api/v1/sessions", "201")
            .unwrap();
    }
    let made = dir.join("made");
    std::fs::create_dir_all(&made).unwrap();
    let [x, _] = super::certificate::recordings(&made);
    let out = made.join("cert.pdf");
    let mut args = vec!["--out", out.to_str().unwrap()];
    // Signed as the row says: by ap, as Approver, under the row's number.
    args.extend([
        "--number",
        "C-1",
        "--issued",
        "2026-12-14",
        "--authorised-by",
        "ap",
        "--signer-role",
        "Approver",
    ]);
    let o = super::certificate::certificate(&made, &[x], &args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pdf = std::fs::read(&out).unwrap();
    // The row states the recordings as the PDF's facts do (the daemon writes both).
    let facts = stagecal::certificate::verify::read_pdf(&pdf)
        .unwrap()
        .facts_json;
    let facts: stagecal::certificate::Facts = serde_json::from_slice(&facts).unwrap();
    let recordings = serde_json::to_string(&facts.recordings).unwrap();
    use sha2::Digest;
    let sha = stagecal::certificate::hex(&sha2::Sha256::digest(&pdf));
    s.put_draft(&CertificateRow {
        number: "C-1".into(),
        request: "{}".into(),
        recordings,
        replaces: None,
        drafted_by: Some("op".into()),
        drafted_ns: 1,
        signed: None,
        pdf: b"draft".to_vec(),
        pdf_sha256: "00".into(),
    })
    .unwrap();
    let sig = Signature {
        by: "ap".into(),
        role: "Approver".into(),
        at_ns: 9,
    };
    s.issue(
        "C-1",
        "00",
        &sig,
        &pdf,
        &sha,
        "POST /api/v1/certificates/C-1/sign",
    )
    .unwrap();
}

fn verify(dir: &Path, more: &[&str]) -> (Option<i32>, String) {
    let o = bin()
        .args(["verify", "--store"])
        .arg(dir)
        .args(more)
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr),
    )
}

/// A copy of the intact store with `sql` applied by hand (the triggers dropped first,
/// as a hand that wants to change the log would).
fn tampered(from: &Path, to: &Path, sql: &str) {
    std::fs::create_dir_all(to).unwrap();
    std::fs::copy(from.join("stagecal.sqlite"), to.join("stagecal.sqlite")).unwrap();
    let c = rusqlite::Connection::open(to.join("stagecal.sqlite")).unwrap();
    for stagecal::store::migrations::Guard { name, .. } in stagecal::store::migrations::GUARDS {
        c.execute_batch(&format!("DROP TRIGGER {name};")).unwrap();
    }
    c.execute_batch(sql).unwrap();
}

#[test]
fn the_store_verifies_and_every_way_of_changing_it_is_found() {
    let tmp = tempfile::tempdir().unwrap();
    let good = tmp.path().join("good");
    store(&good);
    let (code, out) = verify(&good, &[]);
    assert_eq!(code, Some(3), "not all was checked: {out}");
    assert!(out.contains("the audit log's 4 entries chain"), "{out}");
    assert!(
        out.contains(
            "certificate C-1: issued by ap as Approver, as the audit log records at entry 4"
        ),
        "{out}"
    );
    // Checked without the daemon's recordings, and of a certificate that names no
    // revision: the verdict says so.
    assert!(
        out.contains("not checked certificate C-1: names no analysis revision of paper-x.mcap"),
        "{out}"
    );
    assert!(
        out.contains("all that was checked holds (3 not checked, above)"),
        "{out}"
    );

    for (name, sql, want) in [
        ("edit", "UPDATE audit SET who = 'user eve' WHERE seq = 2", "audit entry 2: its fields do not give its hash"),
        ("delete", "DELETE FROM audit WHERE seq = 2", "audit entry 2: missing"),
        (
            "reorder",
            "UPDATE audit SET seq = 100 WHERE seq = 2; UPDATE audit SET seq = 2 WHERE seq = 3; UPDATE audit SET seq = 3 WHERE seq = 100",
            "audit entry 2: does not hold the hash of the entry before it",
        ),
        ("the issued PDF", "UPDATE certificates SET pdf = x'00' WHERE number = 'C-1'", "certificate C-1: its PDF has SHA-256"),
        (
            "the issue's entry",
            "DELETE FROM audit WHERE seq = 4",
            "certificate C-1: the audit log has no record of its issue",
        ),
        (
            "put back to draft",
            "UPDATE certificates SET state = 'draft', signed_by = NULL, signer_role = NULL, signed_ns = NULL WHERE number = 'C-1'",
            "the store holds no issued certificate of that number (deleted, or put back to draft)",
        ),
        (
            "the issued row deleted",
            "DELETE FROM certificates WHERE number = 'C-1'",
            "the store holds no issued certificate of that number",
        ),
        (
            "the signer rewritten",
            "UPDATE certificates SET signed_by = 'mallory' WHERE number = 'C-1'",
            "signed by mallory as Approver at 9 ns; the audit log, at entry 4",
        ),
    ] {
        let dir = tmp.path().join(name.replace(' ', "-"));
        tampered(&good, &dir, sql);
        let before = std::fs::read(dir.join("stagecal.sqlite")).unwrap();
        let (code, out) = verify(&dir, &[]);
        assert_eq!(code, Some(4), "{name}: {out}");
        assert!(out.contains(want), "{name}: {want:?} not in {out}");
        assert!(out.contains("NOT VERIFIED"), "{name}: {out}");
        // Each dropped guard is named, and left missing: verify changes nothing of
        // what it checks.
        for g in stagecal::store::migrations::GUARDS {
            let line = format!("the store's guard {} is missing (dropped outside stagecal)", g.name);
            assert!(out.contains(&line), "{name}: {line:?} not in {out}");
        }
        assert!(
            std::fs::read(dir.join("stagecal.sqlite")).unwrap() == before,
            "{name}: verify changed the store"
        );
    }
    // Only the guards dropped: each named, exit 4, though every row is as it was.
    let dir = tmp.path().join("a-guard-dropped");
    tampered(&good, &dir, "SELECT 1");
    let (code, out) = verify(&dir, &[]);
    assert_eq!(code, Some(4), "{out}");
    assert!(
        out.contains("the store's guard audit_is_append_only_update is missing"),
        "{out}"
    );
    // A store at an older schema is read as it is or not at all: refused, unchanged.
    let old = tmp.path().join("older");
    tampered(&good, &old, "PRAGMA user_version = 5");
    let before = std::fs::read(old.join("stagecal.sqlite")).unwrap();
    let (code, out) = verify(&old, &[]);
    assert_eq!(code, Some(2), "{out}");
    let older = format!(
        "schema version 5, older than the {}",
        stagecal::store::migrations::SUPPORTED_VERSION
    );
    assert!(out.contains(&older), "{out}");
    assert!(std::fs::read(old.join("stagecal.sqlite")).unwrap() == before);

    // The newest hash kept from a run: a log cut after it is found against it.
    let (_, out) = verify(&good, &[]);
    let newest = crate::common::newest_audit_hash(&out);
    let (code, out) = verify(&good, &["--expect", &newest]);
    assert_eq!(code, Some(3), "the recordings not checked: {out}");
    let cut = tmp.path().join("cut");
    tampered(&good, &cut, "DELETE FROM audit WHERE seq = 4");
    let (code, out) = verify(&cut, &["--expect", &newest]);
    assert_eq!(code, Some(4), "{out}");
    assert!(out.contains("the log holds no entry of hash"), "{out}");

    // Arguments that cannot be used are refused (exit 2), never taken as a finding or
    // ignored.
    for (args, want) in [
        (&["--expect", "abc"][..], "64 lower-case hex digits"),
        (
            &["--expect", &newest.to_uppercase()][..],
            "64 lower-case hex digits",
        ),
        (&["--band-um", "0.1"][..], "needs the daemon's --config"),
    ] {
        let (code, out) = verify(&good, args);
        assert_eq!(code, Some(2), "{args:?}: {out}");
        assert!(out.contains(want), "{args:?}: {out}");
    }
    // An empty file is no store (and is not made into one).
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("stagecal.sqlite"), b"").unwrap();
    let (code, out) = verify(&empty, &[]);
    assert_eq!(code, Some(2), "{out}");
    assert!(out.contains("holds no results store"), "{out}");
    assert_eq!(
        std::fs::metadata(empty.join("stagecal.sqlite"))
            .unwrap()
            .len(),
        0
    );
    // A database with no schema, and no WAL beside it: named as what a copy of the
    // file alone, taken while a daemon ran, looks like.
    let bare = tmp.path().join("bare");
    std::fs::create_dir_all(&bare).unwrap();
    {
        let c = rusqlite::Connection::open(bare.join("stagecal.sqlite")).unwrap();
        c.query_row("PRAGMA journal_mode = WAL", [], |r| r.get::<_, String>(0))
            .unwrap();
        c.execute_batch("CREATE TABLE t (a); DROP TABLE t;")
            .unwrap();
    }
    let _ = std::fs::remove_file(bare.join("stagecal.sqlite-wal"));
    let (code, out) = verify(&bare, &[]);
    assert_eq!(code, Some(2), "{out}");
    assert!(out.contains("copy both, or stop the daemon first"), "{out}");
    // A table dropped is a finding (exit 4), not an internal error.
    let dropped = tmp.path().join("dropped");
    tampered(&good, &dropped, "DROP TABLE audit");
    let (code, out) = verify(&dropped, &[]);
    assert_eq!(code, Some(4), "{out}");
    assert!(
        out.contains("the audit log cannot be read as this stagecal wrote it"),
        "{out}"
    );

    let (code, out) = verify(&tmp.path().join("nowhere"), &[]);
    assert_eq!(code, Some(2), "no store there: {out}");
    assert!(
        !tmp.path().join("nowhere").exists(),
        "verify creates nothing"
    );
}
