//! cornerplan

pub mod sim;
