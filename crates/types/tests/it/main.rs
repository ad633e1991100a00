//! Integration tests of hacr-types, one binary.

mod actions;
mod env;
mod masks;
mod objects;
