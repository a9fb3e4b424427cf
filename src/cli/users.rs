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
    /// Remove a user; their token stops working at once.
    Remove {
        /// Their name.
        name: String,
        /// The daemon's configuration.
        #[arg(long)]
        config: Option<PathBuf>,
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

fn store(config: &Option<PathBuf>) -> anyhow::Result<crate::store::Store> {
    let config = match config {
        Some(p) => crate::config::Config::load(p)?,
        None => crate::config::Config::default(),
    };
    Ok(crate::store::Store::open(&config.daemon.data_dir)?)
}

/// Runs `stagecal users`.
pub fn run(cmd: &UsersCommand) -> anyhow::Result<Outcome> {
    match cmd {
        UsersCommand::Add { name, role, config } => {
            let store = store(config)?;
            let token = store.add_user(name, *role, crate::clock::now_ns())?;
            // A token nobody received is a user nobody can be: taken back, so that the
            // command can simply be run again.
            if let Err(e) = crate::outln!("{}", token.expose()) {
                store.remove_user(name)?;
                return Err(e.into());
            }
            crate::outcome::warn(&format!(
                "stagecal users: {} added with the {role} role; the token above is shown this once (send it as Authorization: Bearer <token>)",
                name.trim()
            ));
        }
        UsersCommand::List { config } => {
            let users = store(config)?.users()?;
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
        UsersCommand::Remove { name, config } => {
            store(config)?.remove_user(name)?;
            crate::outln!("removed {}", crate::outcome::for_people(name.trim()))?;
        }
    }
    Ok(Outcome::Ok)
}
