//! stagecal: a measurement pipeline for calibrating a dual-axis flexure positioning stage.
//!
//! # Layout
//!
//! The rooms, bottom first; a room uses only rooms listed before it (checked by
//! `tests/contracts/layering.rs`; the whole map, where changes go and the invariants are in
//! `ARCHITECTURE.md` at the repository root).
//!
//! - [`proto`]: the protobuf messages generated from `schemas/`.
//! - [`model`]: plain data shared by every layer (session header, commands, blocks, frames).
//! - [`clock`], [`sync`], [`outcome`], [`datadir`]: the wall clock (for the shell), one
//!   way to take a lock, the exit-status
//!   policy (with the stdout writer and the signal watch), who may write where (one
//!   owner per directory, one writer per recording).
//! - [`users`]: the daemon's roles, a user's token and the salted hash kept of it.
//! - [`mod@format`]: recording format v1 on MCAP: schemas, writer, recorder thread, streaming
//!   reader, recovery, `info`.
//! - [`source`]: where frames come from: [`source::sim`], the physics twin of the paper's
//!   stage, sensors and NI USB-4432.
//! - [`analysis`]: FUNCTIONAL CORE: regression, error tables, workspace, resolution, dynamics.
//! - [`stage`]: FUNCTIONAL CORE: flexure hinge stiffness, lumped model, stress check.
//! - [`align`]: FUNCTIONAL CORE: clock mapping, settle detection, point capture (sans-io).
//! - [`report`], [`store`]: renderers (text in the paper's layout, Markdown, JSON report
//!   v1, CSV) and the results store (the station's SQLite, its outbox, the central
//!   PostgreSQL store and the forwarder).
//! - [`run`]: one core for every shell: a run's frames become its report, and a report
//!   of runs is finished, the same way whichever shell asks.
//! - [`archive`]: recordings in object storage (S3-compatible or a directory): the
//!   station's verified uploads and the commands' `s3://` and `file://` inputs.
//! - [`pipeline`]: the shell: replay of recordings, live sessions, simulation to a file.
//! - [`nightly`]: the nightly report and its schedule.
//! - [`fleet`]: the fleet view of a central store (every station on one page).
//! - [`config`]: the TOML configuration file (composed of the sections owned before it).
//! - [`daemon`], [`bench`]: the HTTP daemon, the performance figures.
//! - [`cli`]: the command line (the top floor: nothing imports it).
//!
//! Data flows `source -> format (record)`, and `format (read) -> run (align, analysis) -> report`.
//!
//! A command's output reaches stdout only through [`outcome::out`] (the [`out!`] and
//! [`outln!`] macros), whose failure (a closed pipe, a full disk) is an error the
//! command returns: `print!` and `println!` panic instead, so the crate denies them
//! (and `clippy.toml` disallows `std::io::stdout` outside `outcome`).

#![deny(clippy::print_stdout)]

pub mod align;
pub mod analysis;
pub mod archive;
pub mod assets;
pub mod certificate;
pub mod cli;
pub mod clock;
pub mod config;
pub mod daemon;
pub mod datadir;
pub mod fleet;
pub mod format;
pub mod model;
pub mod nightly;
pub mod outcome;
pub mod pipeline;
pub mod proto;
pub mod render;
pub mod report;
pub mod run;
pub mod source;
pub mod stage;
pub mod store;
pub mod sync;
pub mod users;
