//! Kamae's cross-crate integration tests: one binary, one module per concern.

mod alloc_count;
mod broken_db;
mod database_file;
mod hostile;
mod layering;
mod retrieval;
