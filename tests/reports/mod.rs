//! What the reports say: the nightly report end to end (golden files, the page, trends)
//! and its scheduler, the report JSON against its schema, and the identity and people
//! every renderer names.

mod identity;
mod nightly;
mod nightly_pause;
mod people;
mod report_schema;
