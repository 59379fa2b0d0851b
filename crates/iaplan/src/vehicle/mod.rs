//! Vehicle model (placeholder)
