//! FUNCTIONAL CORE: the flexure stage model — circular hinge compliances and
//! stiffnesses ([`hinge`]), the 6-DOF lumped model of one axis with its static ratio
//! and natural frequencies ([`lumped`]), the hinge stress check, the TOML stage
//! description ([`description`]), the paper's Table 3 ([`table3`](mod@table3)) and the
//! `stagecal model` subcommand logic ([`command`]).
//!
//! What it owns: every number derived from the stage's geometry and material. The
//! equations are those of `src/stage/flexure-model.md` (the paper's section 3
//! with its OCR errors corrected).
//!
//! What it must not touch: no clocks, no async, no logging, no global state, and no
//! I/O: a stage file is read by the shell (`run::inputs::stage`) and parsed here
//! ([`description::from_toml_str`]); the text to print is returned, and the caller
//! prints it. It does not depend on the recording, source, pipeline or analysis layers.
//!
//! Results that depend on how the actuator end is modelled carry their
//! [`InputBoundary`]; the static ratio exists only for [`InputBoundary::Held`].
#![deny(missing_docs)]

pub mod command;
pub mod description;
pub mod hinge;
pub mod lumped;
pub mod table3;

pub use description::{
    default_stage, from_toml_str, DescriptionError, Stage, StageDescription, DEFAULT_STAGE_TOML,
};
pub use hinge::{Hinge, HingeError, HingeStiffness};
pub use lumped::{
    natural_frequencies, ratio_closed_form, static_response, static_response_at, AxisMasses,
    Coordinates, Geometry, InputBoundary, LumpedError, Modes, StaticAtInput, StaticResponse,
};
pub use table3::{table3, Table3, Table3Inputs, Table3Values};
