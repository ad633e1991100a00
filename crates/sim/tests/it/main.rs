//! Integration tests of hacr-sim, one binary.

mod expert;
mod export;
mod fixtures;
mod goals;
mod invariants;
mod layouts;
mod metrics;
mod procedural;
mod render;
mod replay;
mod rules;
mod subgoal;
