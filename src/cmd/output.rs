//! The `--output` choice of `fly` and `sitl`: which MAVLink message carries motor commands.

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum OutputArg {
    /// SET_ACTUATOR_CONTROL_TARGET, group 0 upwards (PX4 <= v1.13 or a PX4 build that maps it).
    ActuatorControl,
    /// HIL_ACTUATOR_CONTROLS (HIL/SITL set-ups).
    Hil,
}

impl From<OutputArg> for link::MotorOutput {
    fn from(o: OutputArg) -> Self {
        match o {
            OutputArg::ActuatorControl => link::MotorOutput::ActuatorControlTarget { group: 0 },
            OutputArg::Hil => link::MotorOutput::HilActuatorControls,
        }
    }
}
