//! Mapping task primitives onto the robot hand (paper section 6.2): intermediate target
//! writhe matrices per primitive ([`intermediate`], section 6.2.3) and the IK along them into
//! one continuous, speed-limited joint trajectory ([`trajectory`]).

pub mod compile;
pub mod intermediate;
pub mod join;
pub mod refine;
pub mod roundtrip;
pub mod select;
pub mod trajectory;

pub use trajectory::{map_task, MappingConfig, MappingError, Trajectory, Waypoint, WaypointKind};
