//! cornerplan: offline corner-rounding trajectory planner by input shaping
//! (Cho, Song, Lee & Kim 2018). See README.md and DESIGN.md.

pub mod compensate;
pub mod identify;
pub mod machine;
pub mod parse;
pub mod pipeline;
pub mod plan;
pub mod profile;
pub mod shape;
pub mod sim;
pub mod stream;
pub mod trajectory;
pub mod write;
