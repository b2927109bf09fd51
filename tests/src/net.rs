//! Test helpers (net). Filled by its owner.
