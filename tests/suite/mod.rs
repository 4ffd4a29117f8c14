pub mod cli;
pub mod common;
pub mod invariants;
pub mod simulate;
pub mod vibration;
