//! Controllers and desired motions.

pub mod trajectory;
