pub mod cli;
pub mod common;
pub mod invariants;
pub mod regression;
pub mod vibration;
