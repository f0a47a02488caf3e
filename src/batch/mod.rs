//! Batch runs (placeholder until the sweep branch's foundation is merged).

pub mod tune;
