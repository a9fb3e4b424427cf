//! Session ids: the daemon's choice of a new session's id ([`App::claim_id`]), unique
//! across the daemon's restarts, in the one scheme of [`crate::model::session_id`].

use super::{App, SessionError};
use std::collections::BTreeSet;
use std::sync::Mutex;

impl App {
    /// Chooses the id of a session started at `now` running `program`
    /// ([`crate::model::session_id`], then `-2`, `-3`, ... while taken) and holds it
    /// until the returned claim is dropped. An id is taken when a session of this run
    /// has it, the store has it (sessions of earlier runs: ids never repeat across
    /// restarts) or `<id>.mcap` is in the recordings directory; a refused request
    /// gives its id back, so no id is skipped.
    pub(super) fn claim_id(&self, now: u64, program: &str) -> Result<IdClaim<'_>, SessionError> {
        let base = crate::model::session_id(now, program);
        let mut claimed = crate::sync::lock(&self.sessions.claimed, "session ids");
        for n in 1..=u32::MAX {
            let id = if n == 1 {
                base.clone()
            } else {
                format!("{base}-{n}")
            };
            let stored = self
                .store
                .get_session(&id)
                .map_err(|e| SessionError::Internal(e.to_string()))?
                .is_some();
            let taken = stored
                || claimed.contains(&id)
                || self.entry(&id).is_some()
                || self
                    .config
                    .daemon
                    .recordings_dir
                    .join(format!("{id}.mcap"))
                    .exists();
            if !taken {
                claimed.insert(id.clone());
                return Ok(IdClaim {
                    ids: &self.sessions.claimed,
                    id,
                });
            }
        }
        Err(SessionError::Internal(format!(
            "no free session id {base}-N"
        )))
    }
}

/// A session id chosen by [`App::claim_id`], held from the choice until the session's
/// row is in the store (then the store holds it) or the request is refused (then it is
/// free again): given back when dropped.
pub(super) struct IdClaim<'a> {
    ids: &'a Mutex<BTreeSet<String>>,
    pub(super) id: String,
}

impl Drop for IdClaim<'_> {
    fn drop(&mut self) {
        crate::sync::lock(self.ids, "session ids").remove(&self.id);
    }
}
