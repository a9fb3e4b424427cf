//! The daemon's users: their roles, their tokens and how a token is checked.
//!
//! Owns: [`Role`] (viewer < operator < approver < admin, each holding the rights of
//! those below), [`Token`] (made from 256 random bits of the operating system, shown
//! once), [`Credential`] (what the store keeps of a token: a salted SHA-256, never the
//! token) and [`check_name`].
//!
//! A token reads `stc_<id>_<secret>`: `id` (16 hex digits) finds the user's row, so a
//! check is one lookup and one comparison, and `secret` (64 hex digits, 256 bits) is the
//! part only the holder knows. Salted SHA-256 rather than a slow password hash: the
//! secret is random and as long as the digest, so there is nothing to guess faster than
//! by brute force over 2^256; the salt keeps two stores' digests of one token apart.
//!
//! Must not touch: the store (rows are `store::users`'), HTTP (`daemon::api`'s
//! middleware decides which route needs which role).

use crate::datadir::inputs::hex;
use sha2::{Digest, Sha256};

/// What a user may do; each role may do what the roles before it may.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Role {
    /// Reads.
    Viewer,
    /// Runs sessions, streams, makes reports and draft certificates.
    Operator,
    /// Signs certificates.
    Approver,
    /// Manages users.
    Admin,
}

impl Role {
    /// Every role, lowest first.
    pub const ALL: [Role; 4] = [Role::Viewer, Role::Operator, Role::Approver, Role::Admin];

    /// The role's name, as the CLI, the API and the store spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Operator => "operator",
            Role::Approver => "approver",
            Role::Admin => "admin",
        }
    }

    /// The role named `s` (exactly as [`Role::as_str`] spells it).
    pub fn parse(s: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.as_str() == s)
    }

    /// Whether this role may do what `needed` may.
    pub fn allows(self, needed: Role) -> bool {
        self >= needed
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The longest user name, in characters.
pub const NAME_MAX: usize = 100;

/// A user's name: 1 to [`NAME_MAX`] characters once trimmed, no control characters
/// (it is printed on certificates as the signer). Returns the trimmed name.
pub fn check_name(name: &str) -> Result<&str, BadName> {
    let n = name.trim();
    if n.is_empty() {
        return Err(BadName(
            "a user's name is 1 to 100 characters, not blank".into(),
        ));
    }
    if n.chars().count() > NAME_MAX {
        return Err(BadName(format!(
            "a user's name is at most {NAME_MAX} characters; this one has {}",
            n.chars().count()
        )));
    }
    if n.chars().any(char::is_control) {
        return Err(BadName("a user's name has no control characters".into()));
    }
    if n.contains("stc_") {
        return Err(BadName(
            "a user's name holds no token (stc_…): a name is printed and logged, a token never"
                .into(),
        ));
    }
    if let Some(c) = n.chars().find(|c| invisible(*c)) {
        return Err(BadName(format!(
            "a user's name has no invisible or direction characters (U+{:04X}): two names that look alike would be two people",
            u32::from(c)
        )));
    }
    Ok(n)
}

/// The format characters (Unicode category Cf) a name could hide: the soft hyphen,
/// zero-width ones, direction marks and overrides, the word joiner and its kin, the
/// byte-order mark.
fn invisible(c: char) -> bool {
    matches!(u32::from(c),
        0x00AD | 0x061C | 0x180E | 0x200B..=0x200F | 0x202A..=0x202E | 0x2060..=0x206F | 0xFEFF)
}

/// A name [`check_name`] refuses, and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BadName(pub String);

/// A token as its holder has it: shown once when made, never stored.
#[derive(Clone, PartialEq, Eq)]
pub struct Token {
    id: String,
    secret: String,
}

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "Token({}, <secret>)", self.id)
    }
}

/// The operating system gave no random bytes.
#[derive(Debug, thiserror::Error)]
#[error("the operating system gave no random bytes for a token: {0}")]
pub struct NoRandomness(String);

fn random(n: usize) -> Result<Vec<u8>, NoRandomness> {
    let mut buf = vec![0u8; n];
    getrandom::fill(&mut buf).map_err(|e| NoRandomness(e.to_string()))?;
    Ok(buf)
}

impl Token {
    /// A new token: 64 random bits of id, 256 of secret.
    pub fn generate() -> Result<Token, NoRandomness> {
        Ok(Token {
            id: hex(&random(8)?),
            secret: hex(&random(32)?),
        })
    }

    /// The token given in a request, or `None` when it is not of this form (a shared
    /// `auth_token`, a typo).
    pub fn parse(s: &str) -> Option<Token> {
        let rest = s.strip_prefix("stc_")?;
        let (id, secret) = rest.split_once('_')?;
        let hexes = |t: &str, n: usize| {
            t.len() == n
                && t.bytes()
                    .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
        };
        (hexes(id, 16) && hexes(secret, 64)).then(|| Token {
            id: id.to_string(),
            secret: secret.to_string(),
        })
    }

    /// The id, by which the store finds the user.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The whole token, as its holder sends it.
    pub fn expose(&self) -> String {
        format!("stc_{}_{}", self.id, self.secret)
    }
}

/// What is kept of a token: its id, a salt and SHA-256(salt ‖ token).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Credential {
    /// [`Token::id`].
    pub token_id: String,
    /// 16 random bytes, hex.
    pub salt: String,
    /// SHA-256 of the salt's bytes followed by the token's text, hex.
    pub digest: String,
}

fn digest(salt: &[u8], token: &str) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(salt);
    h.update(token.as_bytes());
    h.finalize().into()
}

fn unhex(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(s.get(i..i + 2)?, 16).ok())
        .collect()
}

impl Credential {
    /// The credential of `token`, with a new salt.
    pub fn of(token: &Token) -> Result<Credential, NoRandomness> {
        Ok(Credential::with_salt(token, &random(16)?))
    }

    /// The credential of `token` with `salt` (tests give their own).
    pub fn with_salt(token: &Token, salt: &[u8]) -> Credential {
        Credential {
            token_id: token.id.clone(),
            salt: hex(salt),
            digest: hex(&digest(salt, &token.expose())),
        }
    }

    /// Whether `token` is the one this was made of, compared over the whole digest in
    /// a time that does not depend on where a wrong token differs. A damaged salt or
    /// digest matches nothing.
    pub fn matches(&self, token: &Token) -> bool {
        let (Some(salt), Some(want)) = (unhex(&self.salt), unhex(&self.digest)) else {
            return false;
        };
        if want.len() != 32 || token.id != self.token_id {
            return false;
        }
        same_digest(&digest(&salt, &token.expose()), &want)
    }
}

/// Whether two digests are equal, in a time that does not depend on where they differ
/// (every byte is looked at); digests of different lengths are not.
pub fn same_digest(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The order of the roles is the order of their rights.
    #[test]
    fn each_role_allows_itself_and_those_below() {
        use Role::*;
        let allowed: Vec<(Role, Role)> = Role::ALL
            .iter()
            .flat_map(|a| Role::ALL.iter().map(move |n| (*a, *n)))
            .filter(|(a, n)| a.allows(*n))
            .collect();
        assert_eq!(
            allowed,
            vec![
                (Viewer, Viewer),
                (Operator, Viewer),
                (Operator, Operator),
                (Approver, Viewer),
                (Approver, Operator),
                (Approver, Approver),
                (Admin, Viewer),
                (Admin, Operator),
                (Admin, Approver),
                (Admin, Admin),
            ]
        );
        for r in Role::ALL {
            assert_eq!(Role::parse(r.as_str()), Some(r));
        }
        assert_eq!(Role::parse("Admin"), None);
        assert_eq!(Role::parse("root"), None);
    }

    /// A token's form: prefix, 16 and 64 lower-case hex digits; anything else is not
    /// one (a shared auth_token is looked at as such).
    #[test]
    fn tokens_parse_only_in_their_form() {
        let t = Token::generate().unwrap();
        let s = t.expose();
        assert_eq!(s.len(), 4 + 16 + 1 + 64);
        assert_eq!(Token::parse(&s), Some(t.clone()));
        assert_ne!(Token::generate().unwrap(), t, "random, not fixed");
        for bad in [
            "",
            "stc_",
            &s[..s.len() - 1],
            &format!("{s}0"),
            &s.to_uppercase(),
            &s.replacen("stc_", "stk_", 1),
            &s.replacen('_', "-", 2),
            "stc_0123456789abcdef_zz23456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef",
        ] {
            assert_eq!(Token::parse(bad), None, "{bad:?}");
        }
        assert!(
            !format!("{t:?}").contains(&t.secret),
            "Debug hides the secret"
        );
    }

    /// The digest by hand: SHA-256 of the salt bytes then the token's text. With salt
    /// 00 01 02 … 0f and the token of id 0…0 and secret 1…1, Python's
    /// `hashlib.sha256(bytes(range(16)) + b"stc_" + b"0"*16 + b"_" + b"1"*64)`.
    #[test]
    fn the_credential_is_a_salted_sha256_and_matches_only_its_token() {
        let t = Token::parse(&format!("stc_{}_{}", "0".repeat(16), "1".repeat(64))).unwrap();
        let salt: Vec<u8> = (0u8..16).collect();
        let c = Credential::with_salt(&t, &salt);
        assert_eq!(c.salt, "000102030405060708090a0b0c0d0e0f");
        assert_eq!(
            c.digest,
            "e1586e97e89b85d28736514ed2145ddc88fa400df4844fcc92060938ce339748"
        );
        assert!(c.matches(&t));
        let other = Token::parse(&format!("stc_{}_{}", "0".repeat(16), "2".repeat(64))).unwrap();
        assert!(!c.matches(&other));
        let other_id = Token::parse(&format!("stc_{}_{}", "1".repeat(16), "1".repeat(64))).unwrap();
        assert!(!c.matches(&other_id));
        let mut damaged = c.clone();
        damaged.digest.pop();
        assert!(!damaged.matches(&t));
        damaged.digest = "zz".repeat(32);
        assert!(!damaged.matches(&t));
        let fresh = Credential::of(&t).unwrap();
        assert_ne!(
            fresh.salt,
            Credential::of(&t).unwrap().salt,
            "a new salt each time"
        );
        assert!(fresh.matches(&t));
    }

    #[test]
    fn digests_are_equal_only_byte_for_byte_and_length_for_length() {
        assert!(same_digest(&[1, 2, 3], &[1, 2, 3]));
        assert!(same_digest(&[], &[]));
        assert!(!same_digest(&[1, 2, 3], &[1, 2, 4]));
        assert!(!same_digest(&[0, 2, 3], &[1, 2, 3]));
        assert!(!same_digest(&[1, 2], &[1, 2, 3]));
        assert!(!same_digest(&[1, 2, 3], &[1, 2]));
    }

    #[test]
    fn names_are_trimmed_bounded_and_printable() {
        assert_eq!(check_name("  Ada Lovelace "), Ok("Ada Lovelace"));
        assert!(check_name("").is_err());
        assert!(check_name("   ").is_err());
        assert!(check_name("a\u{7}b").is_err());
        for hidden in [
            "car\u{ad}ol",
            "zero\u{200b}width",
            "\u{202e}evil",
            "a\u{feff}",
            "b\u{2060}c",
        ] {
            assert!(check_name(hidden).is_err(), "{hidden:?}");
        }
        assert_eq!(check_name("Müller"), Ok("Müller"));
        assert!(
            check_name("stc_0123456789abcdef_00").is_err(),
            "a token for a name"
        );
        assert!(check_name(&"é".repeat(100)).is_ok());
        assert!(check_name(&"é".repeat(101)).is_err());
    }
}
