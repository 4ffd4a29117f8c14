pub mod cli;
pub mod common;
pub mod invariants;
pub mod vibration;
