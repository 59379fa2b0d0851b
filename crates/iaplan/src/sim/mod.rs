//! Simulation of the controlled car: the "true" ego plant the tracking controller drives.

pub mod plant;
