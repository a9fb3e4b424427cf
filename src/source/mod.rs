//! Where frames come from. [`sim`] is the physics twin of the paper's set-up (stage,
//! ECL202 sensors, NI USB-4432); a live session takes its frames from a
//! [`live::LiveSource`], the one contract of a live source: the twin paced in real time
//! ([`twin`]) or a producer's format-v1 stream ([`stream`]). Replay of recordings reads
//! through [`crate::format`].

pub mod live;
pub mod sim;
pub mod stream;
pub mod twin;
