//! Search on the default database (being written).
fn main() {}
