//! Riccati recursion (placeholder).
