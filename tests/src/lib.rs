//! Repository-wide rules (see repo.rs).
