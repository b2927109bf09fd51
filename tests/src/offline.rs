//! Test helpers (offline). Filled by its owner.
