//! The numbers: the aligner (unit tests on synthetic signals, its edges, block splits,
//! slow moves), replay against the twin's truth and against textbook formulas, the
//! ring-down estimator, ISO 230-2, the GUM budget and its headline interval, every
//! verdict either side of its boundary, run coverage, compensation tables and the
//! stage model.

mod align_harness;

mod align_edges;
mod align_slow_move;
mod align_split;
mod align_unit;
mod compensation;
mod coverage;
mod dynamics_truth;
mod headline;
mod iso230;
mod replay_truth;
mod stage_model;
mod truth_reference;
mod uncertainty;
mod verdicts;
