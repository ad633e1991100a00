//! Integration tests of hacr-nn, one binary.

mod adam;
mod conv;
mod ops;
mod schedule;
