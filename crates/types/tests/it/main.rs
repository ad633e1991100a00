//! Integration tests of hacr-types, one binary.

mod actions;
mod masks;
mod objects;
