//! The daemon's audit log: every request that changes state (who, when, what, the
//! outcome) and every result it issues, append-only, as a hash chain. Entry `n` holds
//! the hash of entry `n − 1` (`prev`; 64 zeros for the first) and its own hash, the
//! SHA-256 of the JSON array `[seq, at_ns, who, action, outcome, prev]`, so that an
//! entry edited, deleted or moved breaks the chain at that entry ([`check_chain`]).
//! SQLite triggers refuse updates and deletes as well; the chain is what still shows a
//! change made past them (a dropped trigger, an edited file).
//!
//! What a chain cannot show alone is its newest entries cut off: the newest hash is
//! printed by `stagecal verify --store`, for the lab to keep outside the store.

use super::{sql, Store, StoreError};
use rusqlite::TransactionBehavior;
use sha2::{Digest, Sha256};

/// How far back [`Store::audit_holds_recent`] looks: more entries than the daemon
/// writes from its journal in the second between two replacements of it.
pub const ONCE_WINDOW: i64 = 20_000;

/// The `prev` of the first entry.
pub const GENESIS: &str = "0000000000000000000000000000000000000000000000000000000000000000";

/// One entry of the audit log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AuditEntry {
    /// Its place, 1, 2, …, with no gap.
    pub seq: u64,
    /// When, ns since the Unix epoch.
    pub at_ns: u64,
    /// Who: a user's name, `auth_token` (the shared token), `anyone` (a daemon
    /// without users), or the refused caller (`no token`, `unknown token`).
    pub who: String,
    /// What: `POST /api/v1/...`.
    pub action: String,
    /// The outcome: the status, and for an issued result what was issued.
    pub outcome: String,
    /// The hash of the entry before, hex.
    pub prev: String,
    /// This entry's hash, hex.
    pub hash: String,
}

/// The hash of an entry of these fields.
pub fn entry_hash(
    seq: u64,
    at_ns: u64,
    who: &str,
    action: &str,
    outcome: &str,
    prev: &str,
) -> String {
    let text = serde_json::json!([seq, at_ns, who, action, outcome, prev]).to_string();
    crate::datadir::inputs::hex(&Sha256::digest(text.as_bytes()))
}

/// The outcome of an issue: the certificate, its PDF's SHA-256, who signed it in what
/// role (what `stagecal verify --store` holds each issued row to, both ways).
pub fn issued(number: &str, pdf_sha256: &str, by: &str, role: &str) -> String {
    serde_json::json!({"issued": number, "pdf_sha256": pdf_sha256, "signed_by": by, "signer_role": role})
        .to_string()
}

/// An issue the log records.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Issue {
    /// The certificate's number.
    pub number: String,
    /// Its PDF's SHA-256.
    pub pdf_sha256: String,
    /// Who signed it.
    pub signed_by: String,
    /// In what role.
    pub signer_role: String,
}

/// The issue an entry records, if it is one.
pub fn issue_of(e: &AuditEntry) -> Option<Issue> {
    let v: serde_json::Value = serde_json::from_str(&e.outcome).ok()?;
    let s = |k: &str| v.get(k).and_then(|x| x.as_str()).map(str::to_string);
    Some(Issue {
        number: s("issued")?,
        pdf_sha256: s("pdf_sha256")?,
        signed_by: s("signed_by")?,
        signer_role: s("signer_role")?,
    })
}

/// `text` with every user token in it blanked (a token pasted into a path, a name),
/// so that the append-only log never holds one.
pub fn without_tokens(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find("stc_") {
        out.push_str(&rest[..i]);
        let after = &rest[i..];
        let end = after
            .char_indices()
            .find(|(_, c)| !(c.is_ascii_alphanumeric() || *c == '_'))
            .map_or(after.len(), |(n, _)| n);
        out.push_str("stc_<token>");
        rest = &after[end..];
    }
    out.push_str(rest);
    out
}

/// Where a chain does not hold.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("audit entry {seq}: {why}")]
pub struct ChainBreak {
    /// The first entry that does not hold (or the one expected where one is missing).
    pub seq: u64,
    /// What is wrong with it.
    pub why: String,
}

/// Checks `entries` (in `seq` order as read): numbered 1, 2, … without a gap, each
/// `prev` the hash of the one before, each `hash` its fields' hash. The first break.
pub fn check_chain(entries: &[AuditEntry]) -> Result<(), ChainBreak> {
    let mut prev = GENESIS.to_string();
    for (i, e) in entries.iter().enumerate() {
        let want = i as u64 + 1;
        if e.seq != want {
            return Err(ChainBreak {
                seq: want,
                why: format!("missing: the next entry is {} (deleted, or moved)", e.seq),
            });
        }
        if e.prev != prev {
            return Err(ChainBreak {
                seq: e.seq,
                why: "does not hold the hash of the entry before it (an entry before it was edited, deleted or moved)".into(),
            });
        }
        if entry_hash(e.seq, e.at_ns, &e.who, &e.action, &e.outcome, &e.prev) != e.hash {
            return Err(ChainBreak {
                seq: e.seq,
                why: "its fields do not give its hash (edited)".into(),
            });
        }
        prev = e.hash.clone();
    }
    Ok(())
}

/// Appends an entry inside `tx` (a write transaction: two writers never chain onto
/// the same entry), its `who` and `action` without tokens.
pub(super) fn append_in(
    tx: &rusqlite::Transaction<'_>,
    at_ns: u64,
    who: &str,
    action: &str,
    outcome: &str,
) -> Result<AuditEntry, StoreError> {
    let (who, action) = (without_tokens(who), without_tokens(action));
    let (who, action) = (who.as_str(), action.as_str());
    let last: Option<(i64, String)> = rusqlite::OptionalExtension::optional(tx.query_row(
        "SELECT seq, hash FROM audit ORDER BY seq DESC LIMIT 1",
        [],
        |r| Ok((r.get(0)?, r.get(1)?)),
    ))
    .map_err(sql("append audit entry"))?;
    let (seq, prev) = match last {
        Some((s, h)) => (u64::try_from(s).unwrap_or(0) + 1, h),
        None => (1, GENESIS.to_string()),
    };
    let hash = entry_hash(seq, at_ns, who, action, outcome, &prev);
    tx.execute(
            "INSERT INTO audit (seq, at_ns, who, action, outcome, prev, hash) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
            rusqlite::params![
                i64::try_from(seq).unwrap_or(i64::MAX),
                i64::try_from(at_ns).unwrap_or(i64::MAX),
                who,
                action,
                outcome,
                prev,
                hash
            ],
        )
        .map_err(sql("append audit entry"))?;
    Ok(AuditEntry {
        seq,
        at_ns,
        who: who.into(),
        action: action.into(),
        outcome: outcome.into(),
        prev,
        hash,
    })
}

impl Store {
    /// Appends an entry and returns it, in a write transaction of its own.
    pub fn append_audit(
        &self,
        at_ns: u64,
        who: &str,
        action: &str,
        outcome: &str,
    ) -> Result<AuditEntry, StoreError> {
        let mut conn = self.conn();
        let tx = conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(sql("append audit entry"))?;
        let e = append_in(&tx, at_ns, who, action, outcome)?;
        tx.commit().map_err(sql("append audit entry"))?;
        Ok(e)
    }

    /// Whether one of the newest [`ONCE_WINDOW`] entries is this one (the same time
    /// to the nanosecond, who, what and outcome, as [`append_in`] would write it).
    pub fn audit_holds_recent(
        &self,
        at_ns: u64,
        who: &str,
        action: &str,
        outcome: &str,
    ) -> Result<bool, StoreError> {
        self.read()
            .query_row(
                "SELECT EXISTS (SELECT 1 FROM audit
                                WHERE seq > (SELECT coalesce(max(seq), 0) FROM audit) - ?5
                                  AND at_ns = ?1 AND who = ?2 AND action = ?3 AND outcome = ?4)",
                rusqlite::params![
                    i64::try_from(at_ns).unwrap_or(i64::MAX),
                    without_tokens(who),
                    without_tokens(action),
                    outcome,
                    ONCE_WINDOW
                ],
                |r| r.get(0),
            )
            .map_err(sql("read audit log"))
    }

    /// The whole log, by `seq`.
    pub fn audit(&self) -> Result<Vec<AuditEntry>, StoreError> {
        let conn = self.read();
        let mut stmt = conn
            .prepare("SELECT seq, at_ns, who, action, outcome, prev, hash FROM audit ORDER BY seq")
            .map_err(sql("read audit log"))?;
        let rows = stmt
            .query_map([], |r| {
                Ok(AuditEntry {
                    seq: u64::try_from(r.get::<_, i64>(0)?).unwrap_or(0),
                    at_ns: u64::try_from(r.get::<_, i64>(1)?).unwrap_or(0),
                    who: r.get(2)?,
                    action: r.get(3)?,
                    outcome: r.get(4)?,
                    prev: r.get(5)?,
                    hash: r.get(6)?,
                })
            })
            .map_err(sql("read audit log"))?;
        rows.collect::<Result<_, _>>()
            .map_err(sql("read audit log"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hash by hand: SHA-256 of `[1,5,"ada","POST /x","201","0…0"]`, as Python's
    /// `hashlib.sha256(json.dumps([1,5,"ada","POST /x","201","0"*64], separators=(",", ":")).encode())`.
    #[test]
    fn an_entrys_hash_is_of_its_fields_as_json() {
        assert_eq!(
            entry_hash(1, 5, "ada", "POST /x", "201", GENESIS),
            "bdd20a57fc1d0be0b1a87ee079776863b5f356145d636c4c188c9484a98f167e"
        );
    }

    fn chain() -> (Store, Vec<AuditEntry>) {
        let s = Store::open_in_memory().unwrap();
        for (i, who) in ["ada", "bo", "cy", "di"].iter().enumerate() {
            s.append_audit(i as u64, who, "POST /api/v1/sessions", "201")
                .unwrap();
        }
        let log = s.audit().unwrap();
        (s, log)
    }

    #[test]
    fn an_edit_a_delete_and_a_reorder_each_break_the_chain_where_they_are() {
        let (s, log) = chain();
        assert_eq!(log.len(), 4);
        assert_eq!(log[0].prev, GENESIS);
        assert_eq!(log[1].prev, log[0].hash);
        check_chain(&log).unwrap();
        // Edited: the entry's own hash no longer matches.
        let mut edited = log.clone();
        edited[1].who = "eve".into();
        assert_eq!(check_chain(&edited).unwrap_err().seq, 2);
        // Edited with its hash recomputed: the next entry's prev no longer matches.
        let e = &mut edited[1];
        e.hash = entry_hash(e.seq, e.at_ns, &e.who, &e.action, &e.outcome, &e.prev);
        let b = check_chain(&edited).unwrap_err();
        assert_eq!(b.seq, 3, "{b}");
        // Deleted: a gap.
        let mut deleted = log.clone();
        deleted.remove(2);
        let b = check_chain(&deleted).unwrap_err();
        assert_eq!(b.seq, 3, "{b}");
        assert!(b.why.contains("missing"), "{b}");
        // Deleted and renumbered: the hashes no longer chain.
        for (i, e) in deleted.iter_mut().enumerate() {
            e.seq = i as u64 + 1;
        }
        assert!(check_chain(&deleted).is_err());
        // Reordered.
        let mut moved = log.clone();
        moved.swap(1, 2);
        assert_eq!(check_chain(&moved).unwrap_err().seq, 2);
        // The store itself refuses both.
        let conn = s.conn();
        let err = conn.execute("UPDATE audit SET who = 'eve' WHERE seq = 2", []);
        assert!(err.unwrap_err().to_string().contains("append-only"));
        let err = conn.execute("DELETE FROM audit WHERE seq = 2", []);
        assert!(err.unwrap_err().to_string().contains("append-only"));
    }
}
