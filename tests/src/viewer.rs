//! Test helpers (viewer). Filled by its owner.
