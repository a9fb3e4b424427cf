//! What the reports say: the nightly report end to end (golden files, the page, trends)
//! and its scheduler, the report JSON against its schema, and the identity and people
//! every renderer names.
//!
//! One test binary for the subject (modules inside): each binary links the whole crate,
//! so fewer binaries build and link faster.

mod identity;
mod nightly;
mod nightly_pause;
mod people;
mod report_schema;
