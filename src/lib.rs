//! cornerplan

pub mod identify;
pub mod sim;
