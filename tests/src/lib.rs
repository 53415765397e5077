//! Cross-crate integration tests for Kamae live in `tests/integration.rs` (one test binary).
//!
//! This library holds nothing of its own: the helpers the tests share, such as the traced
//! sketch of a stored pose, are `kamae_core::synthetic`'s, so that core's unit tests and these
//! tests draw the same sketches.
