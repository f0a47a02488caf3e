//! [`Error`]: every error of the library in one type, for programs that call several parts of
//! it and pass errors on with `?`.
//!
//! Each module keeps its own error type (a `thiserror` enum whose message names the file, the
//! element or key and the value: [`crate::model::urdf::ModelError`],
//! [`crate::scenario::ScenarioError`], [`crate::batch::sweep::SweepError`], …); each converts
//! into [`Error`] with `?`, and [`Error`] prints the module's message unchanged.
//!
//! ```
//! use flexarm::prelude::*;
//! fn tip_error(path: &str) -> Result<f64, flexarm::Error> {
//!     let sc = Scenario::load(path)?; // ScenarioError
//!     let r = sc.run()?; // RunError
//!     Ok(r.metrics["tip.max_err_m"])
//! }
//! let e = tip_error("scenarios/no_such_file.toml").unwrap_err();
//! assert!(matches!(e, flexarm::Error::Scenario(_)));
//! assert!(e.to_string().contains("scenarios/no_such_file.toml"), "{e}");
//! ```

/// Any error of the library; the message is the originating module's (file, element or key,
/// value).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A robot description (URDF) does not load.
    #[error(transparent)]
    Model(#[from] crate::model::urdf::ModelError),
    /// A scenario file does not load or validate.
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// A scenario's overrides (`--duration`, `--dt`, `--set`) are wrong.
    #[error(transparent)]
    Override(#[from] crate::scenario::overrides::OverrideError),
    /// A name (backend, precision, integrator, coupling, view) is none of the allowed ones.
    #[error(transparent)]
    Choice(#[from] ParseChoiceError),
    /// A file is not of the kind a command wants.
    #[error(transparent)]
    Kind(#[from] crate::scenario::kind::KindError),
    /// A run could not start, or was cancelled.
    #[error(transparent)]
    Run(#[from] crate::scenario::runner::RunError),
    /// Writing a run's results failed.
    #[error(transparent)]
    Report(#[from] crate::scenario::report::ReportError),
    /// A parameter path is wrong.
    #[error(transparent)]
    Param(#[from] crate::batch::params::ParamError),
    /// The `base` of a sweep or tune file is wrong.
    #[error(transparent)]
    Base(#[from] crate::batch::params::BaseError),
    /// A batch of overridden rollouts ([`crate::batch::front::run_overrides`]) is wrong.
    #[error(transparent)]
    Batch(#[from] crate::batch::front::BatchError),
    /// A sweep failed.
    #[error(transparent)]
    Sweep(#[from] crate::batch::sweep::SweepError),
    /// The batch engine (outputs, blocks of rollouts) failed.
    #[error(transparent)]
    Engine(#[from] crate::batch::engine::EngineError),
    /// A tuning failed.
    #[error(transparent)]
    Tune(#[from] crate::batch::tune::TuneError),
    /// An identification experiment failed.
    #[error(transparent)]
    Identify(#[from] crate::identify::IdentifyError),
    /// Writing an identification's outputs failed.
    #[error(transparent)]
    IdentifyOutput(#[from] crate::identify::work_energy::IdentifyOutputError),
    /// No GPU context could be made.
    #[error(transparent)]
    Gpu(#[from] crate::batch::backend::GpuError),
    /// A piezo model or study is wrong.
    #[error(transparent)]
    Piezo(#[from] crate::piezo::PiezoError),
    /// A piezo sweep failed.
    #[error(transparent)]
    PiezoSweep(#[from] crate::piezo::batch::sweep::PiezoSweepError),
    /// The dynamics cannot be built for this model.
    #[error(transparent)]
    Dynamics(#[from] crate::dynamics::DynamicsError),
    /// A simulator cannot be built.
    #[error(transparent)]
    Simulator(#[from] crate::dynamics::integrate::SimulatorError),
    /// A controller cannot be built.
    #[error(transparent)]
    Controller(#[from] crate::control::model_based::ControllerError),
    /// A desired trajectory is wrong.
    #[error(transparent)]
    Trajectory(#[from] crate::control::trajectory::TrajectoryError),
    /// An output directory is in the way.
    #[error(transparent)]
    Output(#[from] crate::output::policy::OutputError),
    /// A figure could not be drawn or written.
    #[error(transparent)]
    Plot(#[from] crate::output::plot::PlotError),
    /// An animation could not be written.
    #[cfg(feature = "plots")]
    #[error(transparent)]
    Animate(#[from] crate::output::animate::AnimateError),
    /// An MJCF export failed.
    #[error(transparent)]
    Mjcf(#[from] crate::output::mjcf::MjcfError),
    /// The rapier backend cannot realize the model.
    #[cfg(any(feature = "rapier", feature = "rapier-f64"))]
    #[error(transparent)]
    Rapier(#[from] crate::rapier::RapierError),
    /// The thesis reproduction failed or was interrupted.
    #[cfg(feature = "reproduce")]
    #[error(transparent)]
    Reproduce(#[from] crate::reproduce::ReproduceError),
}

pub use crate::model::input::ParseChoiceError;

/// `Result` with the library's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
