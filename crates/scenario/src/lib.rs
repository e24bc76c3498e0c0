//! Scenario files and the closed loop in one process (the `scratchteam sim` engine):
//! team config + gain file -> one controller per robot (or the PID baseline) -> the
//! nonlinear plant -> a time series and a summary. The SITL shim reads the same files.

pub mod controllers;
pub mod file;
pub mod hover;
pub mod run;
pub mod summary;
pub mod sweep;
pub mod timeline;

pub use controllers::ControllerKind;
pub use file::{Scenario, ScenarioError, ScenarioFile, StepAxis};
pub use run::{Flight, Notice, RunOptions, RunResult, run};
pub use summary::{Sample, Summary};
pub use timeline::{TimelineEvent, timeline};
