//! FUNCTIONAL CORE: the statistics of calibration runs — reduction ratio and its
//! confidence interval, positioning-error tables (the paper's Tables 1–2),
//! cross-coupling, workspace, resolution and ISO 230-2 — computed from captured
//! [`Point`](crate::model::Point)s.
//!
//! # What this module owns
//!
//! - [`moments`]: the mergeable accumulators [`Moments`] and [`Regression`] (push +
//!   merge, as statrs' `OnlineMoments`) and the t quantile [`t_975`].
//! - [`run`]: [`analyze_run`], one run's `ratio`, `stroke_um`, `errors`,
//!   `cross_coupling_percent` and `warnings` with the keys of report JSON v1
//!   (`schemas/README.md` section 3), and [`residuals`] for the error plots.
//! - [`coverage`]: run completeness: measured against the planned program, and why
//!   a run is partial.
//! - [`workspace`](mod@workspace): `workspace_um` from the runs' output strokes.
//! - [`resolution`]: small-equal-step runs: detection and the resolution summary.
//! - [`iso230`]: ISO 230-2 bidirectional accuracy, repeatability and reversal.
//! - [`uncertainty`]: the GUM budget of the ratio, strokes and workspace, from the
//!   [`instruments`] figures (`deploy/instruments.toml`, embedded; a file given in its
//!   place is read by the shell, `run::inputs::instruments`, and parsed here).
//! - [`vdi3441`]: the VDI/VDE 3441 figures (Ps, U, Pa, P) of the same groups.
//! - [`positioning`]: a run's ISO 230-2 and VDI/VDE 3441 figures from its points
//!   (which runs qualify, the deviations, the reference ratio).
//! - [`compensation`]: per-direction compensation tables (what to command for an output).
//!
//! # What it must not touch
//!
//! Everything here is a pure function of its arguments: no I/O, no clock, no async, no
//! logging, no global state. It does not read recordings, align samples or render
//! reports; the report layer adds the run's identity (`recording`, `session_id`, `axis`,
//! `input_source`, `points`) around [`RunStats`].
//!
//! # Undefined statistics
//!
//! A statistic that cannot be computed (too few points, a missing role, zero input
//! range, a non-finite value) is `None`, never NaN, and the reason — an [`Undefined`] —
//! is added to the result's `warnings`, naming the keys it nulls.

#![deny(missing_docs)]

pub mod compare;
pub mod compensation;
pub mod coverage;
pub mod dynamics;
pub mod instruments;
pub mod iso230;
pub mod moments;
pub mod positioning;
pub mod resolution;
pub mod run;
pub mod uncertainty;
mod undefined;
pub mod vdi3441;
pub mod workspace;

pub use dynamics::{fit_ringdown, summarize as summarize_dynamics, Dynamics, RingdownFit};
pub use iso230::{iso230_2, Iso230, Iso230Error, Target, TargetStats};
pub use moments::{t_975, Moments, Regression};
pub use positioning::{positioning, Positioning, PositioningError, Reference};
pub use resolution::{analyze_resolution, is_resolution_run, Resolution};
pub use run::{analyze_run, residuals, ErrorStats, Errors, Ratio, RunStats, Strokes};
pub use undefined::Undefined;
pub use vdi3441::{vdi3441, Vdi3441};
pub use workspace::{workspace, Workspace};
