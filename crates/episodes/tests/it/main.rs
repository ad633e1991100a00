//! Integration tests of hacr-episodes, one binary.
