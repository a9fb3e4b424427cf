//! The users of the store against the log's record of them: the log, replayed from its
//! first entry (each user added or removed, and those present when it began to record
//! users), gives who should be there, with what role and credential; the table must
//! hold exactly those. A user put in, raised or removed by hand, or a token swapped in
//! the table, is named.

use super::Said;
use crate::store::{users::user_change_of, AuditEntry, StoredUser, UserChange};
use std::collections::BTreeMap;

/// Who the log says is a user: their role, their credential's hash and the entry.
struct Recorded {
    role: String,
    credential: String,
    seq: u64,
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
            } => {
                // Recorded once, at the first open, before any change is logged.
                if changed || want.contains_key(name.as_str()) || e.who != "stagecal" {
                    sound = false;
                    said.differs(format!("the audit log's entry {} records user {name:?} as present when the log began to record users, after that began (written by hand)", e.seq));
                }
                want.insert(name, recorded(role, credential, e.seq));
            }
            UserChange::Added {
                name,
                role,
                credential,
            } => {
                changed = true;
                if let Some(was) = want.get(name.as_str()) {
                    sound = false;
                    said.differs(format!("the audit log's entry {} adds user {name:?}, who is a user since entry {} (a name is added once until removed)", e.seq, was.seq));
                }
                want.insert(name, recorded(role, credential, e.seq));
            }
            UserChange::Removed { name } => {
                changed = true;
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

fn recorded(role: &str, credential: &str, seq: u64) -> Recorded {
    Recorded {
        role: role.to_string(),
        credential: credential.to_string(),
        seq,
    }
}
