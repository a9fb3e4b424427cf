//! Recording format v1 and what reads and keeps it: the reader on damaged, malformed
//! and foreign-layout files, replay of bad input, the shipped recordings' regeneration
//! check, and the results store.

mod reader_layouts;
mod recordings;
mod replay_bad_input;
mod store;
mod v1;
