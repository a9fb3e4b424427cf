//! `stagecal users`: the daemon's users, in its results store (`[daemon] data_dir` of
//! the configuration): add one (its token printed once, only its salted hash kept),
//! list them, remove one. A running daemon sees the change at its next request.

use crate::outcome::Outcome;
use crate::users::Role;
use std::path::PathBuf;

/// `stagecal users`.
#[derive(Debug, clap::Subcommand)]
pub enum UsersCommand {
    /// Add a user and print their token (shown this once; only its salted SHA-256 is
    /// kept). Viewers read; operators run sessions, reports and draft certificates;
    /// approvers sign certificates; admins may do everything.
    Add {
        /// Their name (printed as the signer of what they sign).
        name: String,
        /// What they may do.
        #[arg(long, value_parser = parse_role)]
        role: Role,
        /// The daemon's configuration (its `[daemon] data_dir` holds the users).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// List the users: name, role, when added.
    List {
        /// The daemon's configuration.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Remove a user; their token stops working at once. The last user of a daemon
    /// without `auth_token` is removed only with --force: the daemon would then take
    /// every request from anyone.
    Remove {
        /// Their name.
        name: String,
        /// The daemon's configuration.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Remove the last user even though the daemon then needs no token.
        #[arg(long)]
        force: bool,
    },
}

fn parse_role(s: &str) -> Result<Role, String> {
    Role::parse(s).ok_or_else(|| {
        format!(
            "{s:?} is no role: one of {}",
            Role::ALL.map(Role::as_str).join(", ")
        )
    })
}

/// The store of `config`'s `[daemon] data_dir`, the configuration, and where the
/// store is, for people (a relative data_dir is relative to where the command runs,
/// as for the daemon: said so).
fn store(
    config: &Option<PathBuf>,
) -> anyhow::Result<(crate::store::Store, crate::config::Config, String)> {
    let config = match config {
        Some(p) => crate::config::Config::load(p)?,
        None => crate::config::Config::default(),
    };
    let dir = &config.daemon.data_dir;
    let shown = std::path::absolute(dir).unwrap_or_else(|_| dir.clone());
    let at = format!(
        "the store in {}{}",
        crate::outcome::for_people(&shown.display().to_string()),
        if dir.is_relative() {
            " ([daemon] data_dir, relative to here)"
        } else {
            ""
        }
    );
    Ok((crate::store::Store::open(dir)?, config, at))
}

/// Whether stdout reaches someone: not closed and not `/dev/null`. (A closed stdout
/// is `/dev/null` by the time `main` runs: Rust's runtime opens it there.)
fn stdout_reaches_someone() -> bool {
    use std::os::unix::fs::MetadataExt;
    let Ok(null) = std::fs::metadata("/dev/null") else {
        return true;
    };
    // SAFETY: fstat writes the status of fd 1 into a zeroed struct of its own type.
    let mut st: libc::stat = unsafe { std::mem::zeroed() };
    if unsafe { libc::fstat(1, &mut st) } != 0 {
        return false;
    }
    !(st.st_rdev == null.rdev() && (st.st_mode & libc::S_IFMT) == libc::S_IFCHR)
}

/// Who runs the command, as the audit log names them: the account of the machine
/// (`command line: uid 1000 (ana)`), since no token of the daemon's is given here.
fn who() -> String {
    // SAFETY: getuid cannot fail; getpwuid returns a pointer into static storage or
    // null, read at once before any other call that could reuse it.
    let uid = unsafe { libc::getuid() };
    let name = unsafe {
        let pw = libc::getpwuid(uid);
        if pw.is_null() || (*pw).pw_name.is_null() {
            None
        } else {
            Some(
                std::ffi::CStr::from_ptr((*pw).pw_name)
                    .to_string_lossy()
                    .into_owned(),
            )
        }
    };
    match name {
        Some(n) => format!("command line: uid {uid} ({n})"),
        None => format!("command line: uid {uid}"),
    }
}

/// Runs `stagecal users`.
pub fn run(cmd: &UsersCommand) -> anyhow::Result<Outcome> {
    match cmd {
        UsersCommand::Add { name, role, config } => {
            if !stdout_reaches_someone() {
                return Err(crate::outcome::Unusable::new(
                    "stdout",
                    "is closed or /dev/null: the token would be shown to no one",
                )
                .into());
            }
            let (store, _, at) = store(config)?;
            let action = format!("stagecal users add {} --role {role}", name.trim());
            let token = store.add_user(name, *role, crate::clock::now_ns(), &who(), &action)?;
            // A token nobody received is a user nobody can be: taken back, so that the
            // command can simply be run again.
            if let Err(e) = crate::outln!("{}", token.expose()) {
                let undo = format!(
                    "stagecal users add {} (its token could not be shown)",
                    name.trim()
                );
                store.remove_user(name, crate::clock::now_ns(), &who(), &undo)?;
                return Err(e.into());
            }
            crate::outcome::warn(&format!(
                "stagecal users: {} added with the {role} role to {at}; the token above is shown this once (send it as Authorization: Bearer <token>)",
                name.trim()
            ));
        }
        UsersCommand::List { config } => {
            let (store, _, at) = store(config)?;
            let users = store.users()?;
            crate::outln!("users of {at}:")?;
            if users.is_empty() {
                crate::outln!("no users: every request that changes state needs no token unless [daemon] auth_token is set")?;
            }
            for u in users {
                let added = chrono::DateTime::from_timestamp_nanos(
                    i64::try_from(u.created_ns).unwrap_or(i64::MAX),
                )
                .format("%Y-%m-%dT%H:%M:%SZ");
                crate::outln!(
                    "{}\t{}\tadded {added}",
                    crate::outcome::for_people(&u.name),
                    u.role
                )?;
            }
        }
        UsersCommand::Remove {
            name,
            config,
            force,
        } => {
            let (store, config, at) = store(config)?;
            let users = store.users()?;
            let last = users.len() == 1 && users[0].name == name.trim();
            if last && config.daemon.auth_token.is_none() && !force {
                return Err(crate::outcome::Unusable::new(
                    format!("stagecal users remove {}", name.trim()),
                    "it is the last user, and this daemon has no auth_token: without users it takes every request from anyone on its listener; add another user first, or give --force",
                )
                .into());
            }
            let action = format!("stagecal users remove {}", name.trim());
            store.remove_user(name, crate::clock::now_ns(), &who(), &action)?;
            crate::outln!(
                "removed {} from {at}",
                crate::outcome::for_people(name.trim())
            )?;
            if last {
                crate::outcome::warn(if config.daemon.auth_token.is_none() {
                    "stagecal users: no users remain, and no auth_token: the daemon now takes every request from anyone on its listener"
                } else {
                    "stagecal users: no users remain: the daemon's auth_token alone opens it"
                });
            }
        }
    }
    Ok(Outcome::Ok)
}
