#![doc = include_str!("../README.md")]

pub mod batch;
pub mod compensate;
pub mod identify;
pub mod machine;
pub mod parse;
pub mod pipeline;
pub mod plan;
pub mod plot;
pub mod profile;
pub mod regress;
pub mod shape;
pub mod shapers;
pub mod sim;
pub mod simulate;
pub mod trajectory;
pub mod write;
