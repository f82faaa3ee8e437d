//! The command line of `unspool`: its definition and what it prints.

pub mod args;
pub mod json;
pub mod print;
