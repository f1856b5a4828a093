//! The subcommands, each a thin layer over the library crates.

pub mod common;
pub mod fk;
pub mod ik;
