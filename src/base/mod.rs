//! The vocabulary every layer shares: colour, hashing and memory figures. Nothing
//! here imports the rest of the crate, so any module may use it.

pub mod color;
pub mod hash;
pub mod memory;

pub use color::Rgb;
