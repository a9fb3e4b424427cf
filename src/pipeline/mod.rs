//! The shell around the functional core: replay of recordings (streaming, one thread
//! per recording up to the cores available).

pub mod live;
pub mod preview;
pub mod reanalyze;
pub mod replay;
pub mod simulate;
pub mod tap;
