//! Small dense kernels (placeholder).
