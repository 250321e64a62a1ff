//! Robot descriptions: URDF parsed into plain data ([`RobotDescription`]), validated, and
//! transformed by a deliberate [`mismatch`] before the plant or the controller's model is built.
//!
//! The plant (rapier) and the model (controller side) are both built from a `RobotDescription`, so
//! the only difference between them is the mismatch the world file states.

mod description;
pub mod mismatch;
pub mod package;
mod root;
mod urdf;
pub mod xml_limits;

pub use description::*;
pub use root::RootJoint;
pub use urdf::{check_inertia, load_urdf, parse_urdf_str, InertiaError, LoadOptions, RobotError};
