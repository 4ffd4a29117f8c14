pub mod batch;
pub mod cli;
pub mod common;
pub mod corpus;
pub mod hostile;
pub mod invariants;
pub mod vibration;
