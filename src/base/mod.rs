//! The vocabulary every layer shares: colour, hashing, memory figures and files. Nothing
//! here imports the rest of the crate, so any module may use it.

pub mod color;
pub mod fs;
pub mod hash;
pub mod memory;
pub mod regs;
pub mod wide;

pub use color::Rgb;
