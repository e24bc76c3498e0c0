//! Robot -> PX4 output function `Motor N` (N in 1..=12): which ActuatorMotors slot each
//! robot's command goes in. ActuatorMotors has 12 slots, so a vehicle has at most 12 motors.

/// Slots in ActuatorMotors.control (`NUM_CONTROLS`).
pub const NUM_CONTROLS: usize = 12;

/// A robot -> motor mapping that is known to be valid.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MotorMap {
    /// `motor[robot]` is the 1-based `Motor N` output function of robot `robot`.
    motor: Vec<u8>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotorError {
    #[error("motor map: {0} robots, PX4's ActuatorMotors drives at most 12 motors")]
    TooMany(usize),
    #[error("motor map: robot {robot} is mapped to motor {motor}, which is not in 1..=12")]
    OutOfRange { robot: usize, motor: u8 },
    #[error("motor map: robots {first} and {second} are both mapped to motor {motor}")]
    Duplicate {
        first: usize,
        second: usize,
        motor: u8,
    },
    #[error("motor commands: {got} values for {robots} robots")]
    Count { got: usize, robots: usize },
    #[error("motor command of robot {robot} is {value}, not a finite number")]
    NotFinite { robot: usize, value: f32 },
}

impl MotorMap {
    /// `motors[robot]` = the robot's `Motor N` (1..=12), each used at most once.
    pub fn new(motors: &[u8]) -> Result<Self, MotorError> {
        if motors.len() > NUM_CONTROLS {
            return Err(MotorError::TooMany(motors.len()));
        }
        for (robot, &motor) in motors.iter().enumerate() {
            if !(1..=NUM_CONTROLS as u8).contains(&motor) {
                return Err(MotorError::OutOfRange { robot, motor });
            }
            if let Some(first) = motors[..robot].iter().position(|&m| m == motor) {
                return Err(MotorError::Duplicate {
                    first,
                    second: robot,
                    motor,
                });
            }
        }
        Ok(Self {
            motor: motors.to_vec(),
        })
    }

    /// Robot r on `Motor r+1`.
    pub fn identity(robots: usize) -> Result<Self, MotorError> {
        if robots > NUM_CONTROLS {
            return Err(MotorError::TooMany(robots));
        }
        Self::new(&(1..=robots as u8).collect::<Vec<_>>())
    }

    pub fn robots(&self) -> usize {
        self.motor.len()
    }

    /// The 1-based motor of `robot`.
    pub fn motor_of(&self, robot: usize) -> Option<u8> {
        self.motor.get(robot).copied()
    }

    /// ActuatorMotors.control from one normalized command per robot, in [0, 1]
    /// (clamped; 0 = minimum thrust). Slots no robot drives are NaN (stopped). A command
    /// that is not finite is an error: a motor is never stopped silently.
    pub fn controls(&self, commands: &[f32]) -> Result<[f32; NUM_CONTROLS], MotorError> {
        if commands.len() != self.motor.len() {
            return Err(MotorError::Count {
                got: commands.len(),
                robots: self.motor.len(),
            });
        }
        let mut out = [f32::NAN; NUM_CONTROLS];
        for (robot, (&value, &motor)) in commands.iter().zip(&self.motor).enumerate() {
            if !value.is_finite() {
                return Err(MotorError::NotFinite { robot, value });
            }
            out[motor as usize - 1] = value.clamp(0.0, 1.0);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_robots_to_their_slots_and_stops_the_rest() {
        let map = MotorMap::new(&[3, 1, 12]).unwrap();
        let c = map.controls(&[0.5, 0.25, 2.0]).unwrap();
        assert_eq!(c[2], 0.5);
        assert_eq!(c[0], 0.25);
        assert_eq!(c[11], 1.0, "clamped to 1");
        for i in [1, 3, 4, 5, 6, 7, 8, 9, 10] {
            assert!(c[i].is_nan(), "slot {i} stopped");
        }
        assert_eq!(map.motor_of(0), Some(3));
    }

    #[test]
    fn rejects_bad_maps_naming_the_robot() {
        assert_eq!(
            MotorMap::new(&[1, 13]),
            Err(MotorError::OutOfRange {
                robot: 1,
                motor: 13
            })
        );
        assert_eq!(
            MotorMap::new(&[0]),
            Err(MotorError::OutOfRange { robot: 0, motor: 0 })
        );
        assert_eq!(
            MotorMap::new(&[2, 5, 2]),
            Err(MotorError::Duplicate {
                first: 0,
                second: 2,
                motor: 2
            })
        );
        assert_eq!(MotorMap::identity(13), Err(MotorError::TooMany(13)));
        assert_eq!(MotorMap::identity(12).unwrap().robots(), 12);
    }

    #[test]
    fn rejects_wrong_count_and_non_finite_commands() {
        let map = MotorMap::identity(2).unwrap();
        assert_eq!(
            map.controls(&[0.1]),
            Err(MotorError::Count { got: 1, robots: 2 })
        );
        assert!(matches!(
            map.controls(&[0.1, f32::NAN]),
            Err(MotorError::NotFinite { robot: 1, .. })
        ));
    }
}
