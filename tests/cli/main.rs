//! The command line as a user meets it, each module through the built binary: exit
//! statuses and messages, the capture flags, the physical bounds, the charset of text
//! output, and the adversarial tables (every command × every hostile input, output,
//! closed stdout and signal).
//!
//! One test binary for the subject (modules inside, as ripgrep keeps its integration
//! tests): each binary links the whole crate, so fewer binaries build and link faster.

#[path = "../common/mod.rs"]
mod common;

mod adversarial;

mod adversarial_attack;
mod adversarial_inputs;
mod adversarial_minor;
mod adversarial_outputs;
mod adversarial_parts;
mod adversarial_signals;
mod adversarial_stdout;
mod bounds;
mod capture_flags;
mod certificate;
mod charset;
mod cli_messages;
mod exit_status;
mod users;
mod verify_store;
