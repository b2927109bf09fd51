//! # cpe-viewer: Rerun logger, viewer layout and the demo (placeholder, filled by issue 4).
