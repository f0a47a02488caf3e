//! Flexible beams: the finite-element reference for flexible links (thesis ch.6).
//!
//! - [`fe`]: planar Euler–Bernoulli Hermite beam elements, boundary conditions (clamped,
//!   pinned, free, rotating hub), point masses, modal analysis.
//! - [`ffr`]: nonlinear floating-frame-of-reference FE model of a planar arm of flexible links
//!   on compliant joints, integrated by RK4 (the validation reference of the assumed-modes
//!   model).

pub mod fe;
pub mod ffr;

pub use fe::{BeamError, BeamFe, BeamSegment, LeftEnd, ModeShape, Modes, PointMass};
pub use ffr::{FfrArm, FfrArmSpec, FfrJoint, FfrLink};
