//! stagecal: a measurement pipeline for calibrating a dual-axis flexure positioning stage.
//!
//! # Layout
//!
//! - [`model`]: plain data shared by every layer (session header, commands, blocks, frames).
//! - [`format`]: recording format v1 on MCAP: schemas, writer, recorder thread, streaming
//!   reader, recovery, `info`.
//! - [`source`]: where frames come from: [`source::sim`], the physics twin of the paper's
//!   stage, sensors and NI USB-4432.
//! - [`stage`]: FUNCTIONAL CORE: flexure hinge stiffness, lumped model, stress check.
//! - [`analysis`]: FUNCTIONAL CORE: regression, error tables, workspace, resolution.
//! - [`cli`]: the command line.
//!
//! Data flows `source -> format (record)`, and `format (read) -> align -> analysis -> report`.

pub mod analysis;
pub mod cli;
pub mod format;
pub mod model;
pub mod source;
pub mod stage;
