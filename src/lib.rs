//! cornerplan

pub mod parse;
