//! Interior-point QP (placeholder).
