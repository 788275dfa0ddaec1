//! Mapping task primitives onto the robot hand (paper section 6.2): intermediate target
//! writhe matrices per primitive ([`intermediate`], section 6.2.3) and the IK along them into
//! one continuous, speed-limited joint trajectory ([`trajectory`]); the fingers that hold the
//! pen are then commanded into it ([`squeeze`]) so that position servos grip.

pub mod intermediate;
pub mod join;
pub mod path;
mod primitive;
pub mod refine;
pub mod roundtrip;
pub mod select;
mod solve;
pub mod squeeze;
pub mod trajectory;
mod waypoints;

pub use path::{Trajectory, Waypoint, WaypointKind};
pub use trajectory::{map_task, MappingConfig, MappingError};
