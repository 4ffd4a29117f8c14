#![doc = include_str!("../README.md")]

pub mod batch;
pub mod compensate;
pub mod geom;
pub mod identify;
pub mod machine;
pub mod parse;
pub mod pipeline;
pub mod plan;
pub mod plot;
pub mod profile;
pub mod regress;
pub mod report;
pub mod response;
pub mod shaper;
/// The shaper module under its former names (the shaping, and the family of designs).
pub use shaper as shape;
pub use shaper::designs as shapers;
pub mod sim;
pub mod simulate;
pub mod sink;
pub mod stream;
pub mod tolerance_mm;
pub mod trajectory;
pub mod write;
