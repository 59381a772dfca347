//! Single-particle physics (in progress).
