//! stagecal: a measurement pipeline for calibrating a dual-axis flexure positioning stage.
//!
//! # Layout
//!
//! - [`model`]: plain data shared by every layer (session header, commands, blocks, frames).
//! - [`mod@format`]: recording format v1 on MCAP: schemas, writer, recorder thread, streaming
//!   reader, recovery, `info`.
//! - [`source`]: where frames come from: [`source::sim`], the physics twin of the paper's
//!   stage, sensors and NI USB-4432.
//! - [`align`]: FUNCTIONAL CORE: clock mapping, settle detection, point capture (sans-io).
//! - [`stage`]: FUNCTIONAL CORE: flexure hinge stiffness, lumped model, stress check.
//! - [`analysis`]: FUNCTIONAL CORE: regression, error tables, workspace, resolution.
//! - [`report`]: renderers (text in the paper's layout, Markdown, JSON report v1, CSV).
//! - [`pipeline`]: the shell: replay of recordings.
//! - [`config`]: the TOML configuration file.
//! - [`datadir`]: who may write where (one owner per directory, one writer per recording).
//! - [`cli`]: the command line.
//!
//! Data flows `source -> format (record)`, and `format (read) -> align -> analysis -> report`.

pub mod align;
pub mod analysis;
pub mod bench;
pub mod cli;
pub mod clock;
pub mod config;
pub mod daemon;
pub mod datadir;
pub mod format;
pub mod model;
pub mod nightly;
pub mod outcome;
pub mod pipeline;
pub mod proto;
pub mod report;
pub mod source;
pub mod stage;
pub mod store;
