//! The protobuf messages of recording format v1: the generated [`crate::proto`] module,
//! re-exported under the format that encodes and decodes them.

pub use crate::proto::*;
