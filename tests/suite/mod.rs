pub mod cli;
pub mod common;
pub mod invariants;
pub mod regression;
pub mod simulate;
pub mod vibration;
