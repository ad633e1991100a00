//! Integration tests of hacr-nn, one binary.

mod adam;
mod checkpoint;
mod conv;
mod decoder;
mod epoch_loop;
mod ops;
mod schedule;
