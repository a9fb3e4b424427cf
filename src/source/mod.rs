//! Where frames come from. [`sim`] is the physics twin of the paper's set-up (stage,
//! ECL202 sensors, NI USB-4432); replay of recordings reads through [`crate::format`].

pub mod sim;
