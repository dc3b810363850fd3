//! Lab benches (filled in with the runner).
fn main() {}
