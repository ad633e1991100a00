//! Integration tests of hacr-sim, one binary.

mod fixtures;
mod goals;
mod invariants;
mod metrics;
mod procedural;
mod render;
mod rules;
