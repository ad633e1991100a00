//! Integration tests of hacr-nn, one binary.

mod adam;
mod conv;
mod schedule;
