//! Kamae's cross-crate integration tests: one binary, one module per concern.

mod database_file;
mod retrieval;
