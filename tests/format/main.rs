//! Recording format v1 and what reads and keeps it: the reader on damaged, malformed
//! and foreign-layout files, replay of bad input, the shipped recordings' regeneration
//! check, and the results store.
//!
//! One test binary for the subject (modules inside): each binary links the whole crate,
//! so fewer binaries build and link faster. The reader's fuzz harness is a binary of its
//! own (`tests/fuzz_reader.rs`): it installs a counting global allocator and a panic
//! hook for the whole process.

mod format;
mod reader_layouts;
mod recordings;
mod replay_bad_input;
mod store;
