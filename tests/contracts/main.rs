//! The docs and the API description against the code, both ways: README.md and
//! deploy/README.md against `--help`, the router and the configuration; deploy/openapi.json
//! against the router, the types and a live daemon; the operator console's routes; and
//! the house's floors (imports flow one way between the crate's rooms).
//!
//! One test binary for the subject (modules inside): each binary links the whole crate,
//! so fewer binaries build and link faster.

/// The HTTP client of the live-daemon tests (`openapi`, `console`).
#[path = "openapi/client.rs"]
mod client;

mod console;
mod docs;
mod features;
mod layering;
mod openapi;
mod render;
