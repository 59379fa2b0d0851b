//! SUMO co-simulation (SPEC §16): SUMO moves the traffic, the planner drives the ego through
//! TraCI.
//!
//! - `traci.rs`: a small TraCI client (message encoding, status replies, simulation step,
//!   context subscriptions, vehicle getters/setters, `moveToXY`, add, the collision list);
//!   every read has a timeout.
//! - `process.rs`: finding `sumo`/`netgenerate` (`--sumo PATH`, `tools/sumo/.venv`, `PATH`,
//!   `SUMO_HOME`), starting `sumo` with a TraCI port, clear errors when it is missing, the
//!   port is taken or SUMO exits.
//! - `network.rs`: the built-in three-lane highway (netgenerate) and its traffic flows.
//! - `run.rs`: one episode (the IA planner through `service`, or SUMO's own driver as the
//!   reference), the ghost workaround, trace and summary.
//!   The courtesy and comfort metrics (SPEC §13) are `sim::courtesy`'s, fed with SUMO's cars
//!   and their reported accelerations, the same code as in our own simulator.
//! - `batch.rs`: seeds in parallel, both drivers, the aggregate table.

pub mod batch;
pub mod network;
pub mod process;
pub mod run;
pub mod traci;
