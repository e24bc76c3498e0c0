//! Control laws for the scratch team, implementing sec. 4 of the VG-ASSC paper (K. Oishi,
//! Y. Amano, T. Jimbo, "Scratch Team of Single-Rotor Robots and Decentralized Cooperative
//! Transportation with Robot Failure") and its PID baseline (appendix B). Equations are
//! cited by their LaTeX label; docs/architecture.md maps labels to numbers.
//!
//! * [`error`]: the broadcast error `xi`, eq. (error), plus `[zddot_e; phiddot_e]`.
//! * [`output`]: the output approximation, eqs. (out4_0), (out4).
//! * [`assc`]: switching function `rho` and switching gain, eqs. (assc), (sw_gain).
//! * [`robot`]: one robot's RFC + VG-ASSC controller with the u0 latch
//!   (eqs. (uf_dec), (assc); sec. 5.1, 6.2).
//! * [`lowpass`]: the 5 Hz u0 filter.
//! * [`from_team`]: a team config + certified gains -> its controllers.
//! * [`allocation`], [`pid`]: the centralized cascade PID baseline.
//!
//! Pure math: no IO, no clock, no threads; all state is fixed-size (nalgebra
//! static matrices, arrays), so no step function allocates.

pub mod allocation;
pub mod angles;
pub mod assc;
pub mod error;
pub mod from_team;
pub mod lowpass;
pub mod output;
pub mod params;
pub mod pid;
pub mod robot;

pub use allocation::NominalAllocation;
pub use assc::{AsscGains, PhiStep, SwitchingFunction, integrate_phi, switching_gain};
pub use error::{BroadcastError, Measurement, Reference, STATE_DIM};
pub use from_team::{TeamError, TeamGains};
pub use lowpass::LowPass;
pub use output::{EtaRow, OutputApprox, OutputCoeffs, OutputMatrix};
pub use params::ParamError;
pub use pid::{
    CascadePid, LoopGains, PidBandwidths, PidConfig, PidGains, PidOutput, RotationGains,
    TranslationGains,
};
pub use robot::{DEFAULT_U0_CUTOFF_HZ, RobotController, RobotParams, RobotStep, ThrustLimits};

/// Compile-time guarantee that the per-step state is stack-only: a `Copy`
/// type cannot own a `Vec`, `Box` or any other heap allocation, so calling
/// `step` on these types cannot allocate for their state.
const _: () = {
    const fn assert_copy<T: Copy>() {}
    assert_copy::<RobotController>();
    assert_copy::<RobotStep>();
    assert_copy::<BroadcastError>();
    assert_copy::<Measurement>();
    assert_copy::<OutputApprox>();
    assert_copy::<CascadePid>();
    assert_copy::<PidOutput>();
    assert_copy::<NominalAllocation>();
};
