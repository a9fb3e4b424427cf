//! The pipeline from a recording to what it reports, as one test binary with a module
//! per subject: `analysis` (the numbers against hand-derived values and the twin's
//! truth), `format` (recording format v1, its reader and the results store) and
//! `reports` (the nightly report, the report schema, the identity every renderer names).
//!
//! Each test binary links the whole crate, so subjects share a binary where they can:
//! the others are `cli` and `daemon` (processes of the binary), `contracts` (the docs
//! and the API description against the code) and `fuzz_reader` (a counting global
//! allocator and a panic hook for its whole process).

mod analysis;
mod format;
mod reports;
