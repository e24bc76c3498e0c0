//! A valid 4-robot square team that the tests break one rule at a time.

pub const SQUARE: &str = r#"
name = "square"

[payload]
mass = 3.0
inertia = [0.4, 0.4, 0.5]
com = [0.0, 0.0, 0.0]

[[robot_type]]
name = "A"
max_thrust = 15.0
c_q = 0.162
motor_time_constant = 0.01

[[robot]]
id = 1
type = "A"
quadrant = 1
position = [0.3, 0.3, 0.0]
direction = -1
channel = 0

[[robot]]
id = 2
type = "A"
quadrant = 2
position = [-0.3, 0.3, 0.0]
direction = 1
channel = 1

[[robot]]
id = 3
type = "A"
quadrant = 3
position = [-0.3, -0.3, 0.0]
direction = -1
channel = 2

[[robot]]
id = 4
type = "A"
quadrant = 4
position = [0.3, -0.3, 0.0]
direction = 1
channel = 3

[design]
mass_range = [2.0, 5.0]
com_range = [[0.05, 0.05], [-0.05, 0.05], [-0.05, -0.05], [0.05, -0.05]]
c_x = [1.0, 2.0, 1.5, 0.5, 0.06]
c_y = [1.0, 2.0, 1.5, 0.5, 0.06]
c_z = [1.0, 1.0, 0.25]
c_psi = [1.0, 1.0, 0.25]
tau = [0.4, 60.0, 0.6]
k_high = 49.0
k_low = 7.0
"#;

/// `SQUARE` with one textual replacement, which must apply.
#[allow(dead_code)] // each test binary includes this module; not all use every helper
pub fn square_with(from: &str, to: &str) -> String {
    assert!(SQUARE.contains(from), "test bug: `{from}` not in SQUARE");
    SQUARE.replacen(from, to, 1)
}
