//! Beam models: reference geometry and supports, the SE(2) element, its inertia, and the
//! assembled SE(2) beam; the SE(3) section, element and
//! assembled beam.

pub mod geometry;
pub mod mass;
pub mod se3_beam;
pub mod se3_element;
pub mod se3_symmetry;
pub mod se_beam;
pub mod se_element;
pub mod section;
pub mod vk;

pub use geometry::{DofMap, Geometry, Support};
pub use mass::{MassKind, SectionInertia};
pub use se_beam::{BeamParams, SeBeam};
pub use se_element::SectionStiffness;
