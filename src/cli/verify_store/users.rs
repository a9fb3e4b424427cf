//! The users of the store against the log's record of them: the log, replayed from its
//! first entry (each user added or removed, and those present when it began to record
//! users), gives who should be there, with what role and credential; the table must
//! hold exactly those. A user put in, raised or removed by hand, or a token swapped in
//! the table, is named.

use super::Said;
use crate::store::{users::user_change_of, AuditEntry, StoredUser, UserChange};
use std::collections::BTreeMap;

/// Who the log says is a user: their role, their credential's hash, when they were
/// added and the entry.
struct Recorded {
    role: String,
    credential: String,
    created_ns: u64,
    seq: u64,
}

/// Whether `who` could change users while `users` were the daemon's: the command
/// line, the shared token (an admin), anyone on a daemon with no user yet, or one of
/// its admins.
fn may_change_users(who: &str, users: &BTreeMap<&str, Recorded>) -> bool {
    if who == "auth_token" || who.starts_with("command line: uid ") {
        return true;
    }
    if who == "anyone" {
        return users.is_empty();
    }
    who.strip_prefix("user ")
        .and_then(|n| users.get(n))
        .is_some_and(|r| r.role == "admin")
}

pub(super) fn users(stored: &[StoredUser], log: &[AuditEntry], said: &mut Said) {
    let mut want: BTreeMap<&str, Recorded> = BTreeMap::new();
    let mut changed = false;
    let mut sound = true;
    let changes: Vec<(&AuditEntry, UserChange)> = log
        .iter()
        .filter_map(|e| user_change_of(e).map(|c| (e, c)))
        .collect();
    for (e, c) in &changes {
        match c {
            UserChange::Present {
                name,
                role,
                credential,
                created_ns,
            } => {
                // Recorded once, at the first open, before any change is logged.
                if changed || want.contains_key(name.as_str()) || e.who != "stagecal" {
                    sound = false;
                    said.differs(format!("the audit log's entry {} records user {name:?} as present when the log began to record users, after that began (written by hand)", e.seq));
                }
                want.insert(name, recorded(role, credential, *created_ns, e.seq));
            }
            UserChange::Added {
                name,
                role,
                credential,
            } => {
                changed = true;
                if !may_change_users(&e.who, &want) {
                    sound = false;
                    said.differs(format!("the audit log's entry {} adds user {name:?} by {:?}, who could not add users then (no admin, the shared token or the command line)", e.seq, e.who));
                }
                if let Some(was) = want.get(name.as_str()) {
                    sound = false;
                    said.differs(format!("the audit log's entry {} adds user {name:?}, who is a user since entry {} (a name is added once until removed)", e.seq, was.seq));
                }
                want.insert(name, recorded(role, credential, e.at_ns, e.seq));
            }
            UserChange::Removed { name } => {
                changed = true;
                if !may_change_users(&e.who, &want) {
                    sound = false;
                    said.differs(format!("the audit log's entry {} removes user {name:?} by {:?}, who could not remove users then (no admin, the shared token or the command line)", e.seq, e.who));
                }
                if want.remove(name.as_str()).is_none() {
                    sound = false;
                    said.differs(format!(
                        "the audit log's entry {} removes user {name:?}, who was no user",
                        e.seq
                    ));
                }
            }
        }
    }
    for s in stored {
        let name = s.user.name.as_str();
        match want.remove(name) {
            None => {
                sound = false;
                said.differs(format!("user {name:?} ({}) is in the store, and the audit log records no adding of them (added outside stagecal)", s.user.role));
            }
            Some(r) if r.role != s.user.role.as_str() => {
                sound = false;
                said.differs(format!("user {name:?} has the {} role in the store, and the {} role as the audit log's entry {} records them (changed outside stagecal)", s.user.role, r.role, r.seq));
            }
            Some(r) if r.credential != s.credential => {
                sound = false;
                said.differs(format!("user {name:?}: their token is not the one the audit log's entry {} records (replaced outside stagecal: another token now opens the daemon as them)", r.seq));
            }
            Some(r) if r.created_ns != s.user.created_ns => {
                sound = false;
                said.differs(format!("user {name:?} was added at {} ns as the audit log's entry {} records, and the store says {} ns (changed outside stagecal)", r.created_ns, r.seq, s.user.created_ns));
            }
            Some(_) => {}
        }
    }
    for (name, r) in &want {
        sound = false;
        said.differs(format!("user {name:?} was added at the audit log's entry {} and never removed, and the store holds no such user (removed outside stagecal)", r.seq));
    }
    if sound {
        said.holds(format!(
            "the store's {} user{} are those the audit log records ({} change{} of users), each with the role and the token it records",
            stored.len(),
            if stored.len() == 1 { "" } else { "s" },
            changes.len(),
            if changes.len() == 1 { "" } else { "s" },
        ));
    }
}

fn recorded(role: &str, credential: &str, created_ns: u64, seq: u64) -> Recorded {
    Recorded {
        role: role.to_string(),
        credential: credential.to_string(),
        created_ns,
        seq,
    }
}
