//! The daemon's users: name, role and a token's credential (`users::Credential`), in the
//! station's own database, so that `stagecal users add` takes effect for a running
//! daemon at its next request and a removed user's token stops working at once. Users
//! stay with their station: they are not forwarded to a central store.

use super::{sql, Store, StoreError};
use crate::users::{Credential, Role, Token};
use rusqlite::{params, OptionalExtension};

/// One user, without their credential.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct User {
    /// Their name (printed as a certificate's signer).
    pub name: String,
    /// What they may do.
    pub role: Role,
    /// When they were added, ns since the Unix epoch.
    pub created_ns: u64,
}

/// A user the store cannot add or find.
#[derive(Debug, thiserror::Error)]
pub enum UserError {
    /// The store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A user of this name exists.
    #[error("a user named {0:?} exists already, in this or another case (stagecal users remove it first to give it a new token or role)")]
    Exists(String),
    /// No user of this name.
    #[error("no user named {0:?}")]
    Unknown(String),
    /// The name is not one a user may have.
    #[error(transparent)]
    Name(#[from] crate::users::BadName),
    /// No randomness for the token.
    #[error(transparent)]
    Random(#[from] crate::users::NoRandomness),
}

impl UserError {
    /// Whether the command's input is at fault (a name taken, unknown or not allowed),
    /// not the store.
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            UserError::Exists(_) | UserError::Unknown(_) | UserError::Name(_)
        )
    }
}

fn decode(name: String, role: String, created: i64) -> Result<User, StoreError> {
    let role = Role::parse(&role).ok_or_else(|| StoreError::Corrupt {
        what: format!("users row {name:?}: role {role:?} is no role"),
    })?;
    Ok(User {
        name,
        role,
        created_ns: u64::try_from(created).unwrap_or(0),
    })
}

impl Store {
    /// Adds a user with `role` and returns their token, the only time it is ever shown.
    ///
    /// The change is an entry of the audit log in the same transaction, by `who`
    /// doing `action` (a request of the API, or `stagecal users add` on the command
    /// line), so that no user is ever added or removed without a trace.
    pub fn add_user(
        &self,
        name: &str,
        role: Role,
        now_ns: u64,
        who: &str,
        action: &str,
    ) -> Result<Token, UserError> {
        let name = crate::users::check_name(name)?;
        // Who may sign is printed on what they sign, in a font of Latin-1.
        if role.allows(Role::Approver) && !crate::certificate::pdf::printable(name) {
            return Err(UserError::Name(crate::users::BadName(format!(
                "{name:?} may sign certificates ({role}), whose font prints Latin-1 and a few more: write the name in Latin letters"
            ))));
        }
        let token = Token::generate()?;
        let c = Credential::of(&token)?;
        let created = i64::try_from(now_ns).unwrap_or(i64::MAX);
        let mut conn = self.conn();
        let tx = conn
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)
            .map_err(sql("add user"))?;
        // Names that differ only in case are one person to a reader.
        let n = tx
            .execute(
                "INSERT INTO users (name, role, token_id, salt, digest, created_ns)
                 SELECT ?1, ?2, ?3, ?4, ?5, ?6
                 WHERE NOT EXISTS (SELECT 1 FROM users WHERE name = ?1 COLLATE NOCASE)
                 ON CONFLICT (name) DO NOTHING",
                params![name, role.as_str(), c.token_id, c.salt, c.digest, created],
            )
            .map_err(sql("add user"))?;
        if n == 0 {
            return Err(UserError::Exists(name.to_string()));
        }
        let outcome = serde_json::json!({"user_added": name, "role": role.as_str()}).to_string();
        super::audit::append_in(&tx, now_ns, who, action, &outcome)?;
        tx.commit().map_err(sql("add user"))?;
        Ok(token)
    }

    /// Removes the user `name`; their token stops working at once. An entry of the
    /// audit log, as [`Store::add_user`] says.
    pub fn remove_user(
        &self,
        name: &str,
        now_ns: u64,
        who: &str,
        action: &str,
    ) -> Result<(), UserError> {
        let mut conn = self.conn();
        let tx = conn
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)
            .map_err(sql("remove user"))?;
        let n = tx
            .execute("DELETE FROM users WHERE name = ?1", [name.trim()])
            .map_err(sql("remove user"))?;
        if n == 0 {
            return Err(UserError::Unknown(name.trim().to_string()));
        }
        let outcome = serde_json::json!({"user_removed": name.trim()}).to_string();
        super::audit::append_in(&tx, now_ns, who, action, &outcome)?;
        tx.commit().map_err(sql("remove user"))?;
        Ok(())
    }

    /// Every user, by name.
    pub fn users(&self) -> Result<Vec<User>, StoreError> {
        let conn = self.conn();
        let mut stmt = conn
            .prepare("SELECT name, role, created_ns FROM users ORDER BY name")
            .map_err(sql("list users"))?;
        let rows = stmt
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
            .map_err(sql("list users"))?;
        let mut out = Vec::new();
        for row in rows {
            let (name, role, created) = row.map_err(sql("list users"))?;
            out.push(decode(name, role, created)?);
        }
        Ok(out)
    }

    /// Whether any user exists (then every mutating request needs a token).
    pub fn has_users(&self) -> Result<bool, StoreError> {
        self.conn()
            .query_row("SELECT EXISTS (SELECT 1 FROM users)", [], |r| r.get(0))
            .map_err(sql("count users"))
    }

    /// The user whose token `token` is, or `None` (no such id, or the secret differs).
    pub fn user_of(&self, token: &Token) -> Result<Option<User>, StoreError> {
        let conn = self.conn();
        let row: Option<(String, String, i64, String, String)> = conn
            .query_row(
                "SELECT name, role, created_ns, salt, digest FROM users WHERE token_id = ?1",
                [token.id()],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?)),
            )
            .optional()
            .map_err(sql("find user"))?;
        let Some((name, role, created, salt, digest)) = row else {
            return Ok(None);
        };
        let c = Credential {
            token_id: token.id().to_string(),
            salt,
            digest,
        };
        if !c.matches(token) {
            return Ok(None);
        }
        decode(name, role, created).map(Some)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_token_finds_its_user_and_nothing_else_does() {
        let s = Store::open_in_memory().unwrap();
        assert!(!s.has_users().unwrap());
        let t = s
            .add_user(" ada ", Role::Approver, 7, "test", "test")
            .unwrap();
        assert!(s.has_users().unwrap());
        let u = s.user_of(&t).unwrap().unwrap();
        assert_eq!(
            u,
            User {
                name: "ada".into(),
                role: Role::Approver,
                created_ns: 7
            }
        );
        // The same id with another secret, and an id nobody has.
        let forged = Token::parse(&format!("stc_{}_{}", t.id(), "0".repeat(64))).unwrap();
        assert_eq!(s.user_of(&forged).unwrap(), None);
        assert_eq!(s.user_of(&Token::generate().unwrap()).unwrap(), None);
        // The token itself is nowhere in the database.
        let secret = t.expose();
        let stored: String = s
            .conn()
            .query_row(
                "SELECT name || role || token_id || salt || digest FROM users",
                [],
                |r| r.get(0),
            )
            .unwrap();
        assert!(!stored.contains(&secret[21..]), "the secret is not stored");
        for taken in ["ada", "ADA", "Ada"] {
            assert!(matches!(
                s.add_user(taken, Role::Viewer, 8, "test", "test"),
                Err(UserError::Exists(_))
            ));
        }
        assert!(matches!(
            s.add_user("\u{1b}[2J", Role::Viewer, 8, "test", "test"),
            Err(UserError::Name(_))
        ));
        assert!(matches!(
            s.add_user("Пётр", Role::Approver, 8, "test", "test"),
            Err(UserError::Name(_))
        ));
        s.add_user("Пётр", Role::Operator, 8, "test", "test")
            .unwrap();
        s.remove_user("Пётр", 2, "test", "test").unwrap();
        s.remove_user("ada", 2, "test", "test").unwrap();
        assert_eq!(
            s.user_of(&t).unwrap(),
            None,
            "removed: the token stops working"
        );
        assert!(matches!(
            s.remove_user("ada", 2, "test", "test"),
            Err(UserError::Unknown(_))
        ));
        assert!(!s.has_users().unwrap());
    }

    #[test]
    fn a_damaged_role_is_an_error_not_a_role() {
        let s = Store::open_in_memory().unwrap();
        let t = s.add_user("bo", Role::Viewer, 1, "test", "test").unwrap();
        s.conn()
            .execute("UPDATE users SET role = 'root'", [])
            .unwrap();
        assert!(matches!(s.user_of(&t), Err(StoreError::Corrupt { .. })));
        assert!(matches!(s.users(), Err(StoreError::Corrupt { .. })));
    }
}
