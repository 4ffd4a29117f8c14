pub mod cli;
pub mod common;
pub mod invariants;
pub mod stream;
pub mod vibration;
