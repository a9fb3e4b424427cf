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

/// What the audit log records of a user's credential: the SHA-256 of the JSON array
/// `[token_id, salt, digest]`, hex. Neither the token nor a way to it (the digest is
/// of a 256-bit random secret), yet a credential replaced in the table no longer
/// gives it, so `stagecal verify --store` finds a token swapped outside stagecal.
pub fn credential_hash(token_id: &str, salt: &str, digest: &str) -> String {
    use sha2::Digest;
    let text = serde_json::json!([token_id, salt, digest]).to_string();
    crate::datadir::inputs::hex(&sha2::Sha256::digest(text.as_bytes()))
}

/// A user as the table holds them, with their credential's hash.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredUser {
    /// The user.
    pub user: User,
    /// [`credential_hash`] of their row.
    pub credential: String,
}

/// A change of users the audit log records (its entry's outcome).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum UserChange {
    /// A user the store held when the log began to record users (a store made before
    /// it did, at its first open by this version).
    Present {
        /// Their name.
        name: String,
        /// Their role.
        role: String,
        /// Their credential's hash.
        credential: String,
        /// When they were added, as the table said then.
        created_ns: u64,
    },
    /// A user added.
    Added {
        /// Their name.
        name: String,
        /// Their role.
        role: String,
        /// Their credential's hash.
        credential: String,
    },
    /// A user removed.
    Removed {
        /// Their name.
        name: String,
    },
}

/// The change of users an entry records, if it records one.
pub fn user_change_of(e: &super::AuditEntry) -> Option<UserChange> {
    let v: serde_json::Value = serde_json::from_str(&e.outcome).ok()?;
    let s = |k: &str| v.get(k).and_then(|x| x.as_str()).map(str::to_string);
    if let Some(name) = s("user_removed") {
        return Some(UserChange::Removed { name });
    }
    let (role, credential) = (s("role")?, s("credential")?);
    match (s("user_added"), s("user_present")) {
        (Some(name), None) => Some(UserChange::Added {
            name,
            role,
            credential,
        }),
        (None, Some(name)) => Some(UserChange::Present {
            name,
            role,
            credential,
            created_ns: v.get("created_ns").and_then(|x| x.as_u64())?,
        }),
        _ => None,
    }
}

/// Records, once, the users a store holds when it is first opened by a version whose
/// log records users (a `user_present` entry each, as `stagecal`), so that from then
/// on every user row answers to the log.
pub(super) fn record_present(conn: &mut rusqlite::Connection) -> Result<(), StoreError> {
    super::once(conn, "users_recorded", "record the users present", |tx| {
        type Row = (String, String, String, String, String, i64);
        let present: Vec<Row> = {
            let mut stmt = tx
                .prepare("SELECT name, role, token_id, salt, digest, created_ns FROM users ORDER BY name")
                .map_err(sql("list users"))?;
            let rows = stmt
                .query_map([], |r| {
                    Ok((
                        r.get(0)?,
                        r.get(1)?,
                        r.get(2)?,
                        r.get(3)?,
                        r.get(4)?,
                        r.get(5)?,
                    ))
                })
                .map_err(sql("list users"))?;
            rows.collect::<Result<_, _>>().map_err(sql("list users"))?
        };
        for (name, role, token_id, salt, digest, created) in &present {
            let outcome = serde_json::json!({
                "user_present": name,
                "role": role,
                "credential": credential_hash(token_id, salt, digest),
                "created_ns": created,
            })
            .to_string();
            super::audit::append_in(
                tx,
                crate::clock::now_ns(),
                "stagecal",
                "users present when the log began to record them",
                &outcome,
            )?;
        }
        Ok(())
    })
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
        let outcome = serde_json::json!({
            "user_added": name,
            "role": role.as_str(),
            "credential": credential_hash(&c.token_id, &c.salt, &c.digest),
        })
        .to_string();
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
        let conn = self.read();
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

    /// Every user with their credential's hash, by name (what `verify --store` holds
    /// to the log).
    pub fn stored_users(&self) -> Result<Vec<StoredUser>, StoreError> {
        let conn = self.read();
        let mut stmt = conn
            .prepare(
                "SELECT name, role, created_ns, token_id, salt, digest FROM users ORDER BY name",
            )
            .map_err(sql("list users"))?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, String>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, i64>(2)?,
                    r.get::<_, String>(3)?,
                    r.get::<_, String>(4)?,
                    r.get::<_, String>(5)?,
                ))
            })
            .map_err(sql("list users"))?;
        let mut out = Vec::new();
        for row in rows {
            let (name, role, created, token_id, salt, digest) = row.map_err(sql("list users"))?;
            out.push(StoredUser {
                credential: credential_hash(&token_id, &salt, &digest),
                user: decode(name, role, created)?,
            });
        }
        Ok(out)
    }

    /// Whether any user exists (then every mutating request needs a token).
    pub fn has_users(&self) -> Result<bool, StoreError> {
        self.read()
            .query_row("SELECT EXISTS (SELECT 1 FROM users)", [], |r| r.get(0))
            .map_err(sql("count users"))
    }

    /// The user whose token `token` is, or `None` (no such id, or the secret differs).
    pub fn user_of(&self, token: &Token) -> Result<Option<User>, StoreError> {
        let conn = self.read();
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

    #[test]
    fn each_change_of_users_is_recorded_with_the_credential_the_table_holds() {
        let s = Store::open_in_memory().unwrap();
        s.add_user("bo", Role::Viewer, 1, "user ad", "POST /api/v1/users")
            .unwrap();
        let stored = s.stored_users().unwrap();
        let log = s.audit().unwrap();
        assert_eq!(log.len(), 1);
        assert_eq!((log[0].who.as_str(), log[0].at_ns), ("user ad", 1));
        assert_eq!(
            user_change_of(&log[0]),
            Some(UserChange::Added {
                name: "bo".into(),
                role: "viewer".into(),
                credential: stored[0].credential.clone(),
            })
        );
        // The hash is of the row's three columns, as JSON.
        let (id, salt, digest): (String, String, String) = s
            .conn()
            .query_row("SELECT token_id, salt, digest FROM users", [], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?))
            })
            .unwrap();
        use sha2::Digest;
        let text = format!("[{id:?},{salt:?},{digest:?}]");
        assert_eq!(
            stored[0].credential,
            crate::datadir::inputs::hex(&sha2::Sha256::digest(text.as_bytes()))
        );
        s.remove_user("bo", 2, "user ad", "DELETE /api/v1/users/bo")
            .unwrap();
        assert_eq!(
            user_change_of(&s.audit().unwrap()[1]),
            Some(UserChange::Removed { name: "bo".into() })
        );
        // A refused change logs nothing.
        assert!(s.remove_user("bo", 3, "x", "y").is_err());
        assert_eq!(s.audit().unwrap().len(), 2);
    }

    #[test]
    fn the_users_of_an_older_store_are_recorded_once_at_its_first_open() {
        let dir = tempfile::tempdir().unwrap();
        {
            let s = Store::open(dir.path()).unwrap();
            s.add_user("ana", Role::Admin, 1, "t", "t").unwrap();
            // As a store of the version before: its users unrecorded, no flag.
            s.conn()
                .execute_batch(
                    "DROP TRIGGER IF EXISTS audit_is_append_only_delete;
                     DELETE FROM audit; DELETE FROM settings WHERE key = 'users_recorded';",
                )
                .unwrap();
        }
        for _ in 0..2 {
            let s = Store::open(dir.path()).unwrap();
            let log = s.audit().unwrap();
            assert_eq!(log.len(), 1, "{log:?}");
            assert_eq!(log[0].who, "stagecal");
            assert!(matches!(
                user_change_of(&log[0]),
                Some(UserChange::Present { name, role, credential, .. })
                    if name == "ana" && role == "admin" && credential == s.stored_users().unwrap()[0].credential
            ));
        }
    }
}
