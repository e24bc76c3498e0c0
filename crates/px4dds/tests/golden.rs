//! Golden CDR bytes, built by hand from PX4's layout rule (fields in `.msg` order, each
//! aligned to its own size from the end of the 4-byte encapsulation header), not by
//! round-tripping the encoder; and decoding of the same bytes.

use px4dds::px4_msgs::{v1_15, v1_16, v1_17, v1_18};
use px4dds::{Release, message_info, wire};

/// A hand-written CDR sample: `at` checks each field starts where the layout says.
struct Sample(Vec<u8>);

impl Sample {
    fn new() -> Self {
        Sample(vec![0x00, 0x01, 0x00, 0x00])
    }
    /// Current payload offset (after the header).
    fn at(self, offset: usize) -> Self {
        assert_eq!(self.0.len() - 4, offset, "layout offset");
        self
    }
    fn pad(mut self, n: usize) -> Self {
        self.0.extend(std::iter::repeat_n(0, n));
        self
    }
    fn raw(mut self, b: &[u8]) -> Self {
        self.0.extend_from_slice(b);
        self
    }
    fn u8(self, v: u8) -> Self {
        self.raw(&[v])
    }
    fn u16(self, v: u16) -> Self {
        self.raw(&v.to_le_bytes())
    }
    fn u32(self, v: u32) -> Self {
        self.raw(&v.to_le_bytes())
    }
    fn u64(self, v: u64) -> Self {
        self.raw(&v.to_le_bytes())
    }
    fn f32(self, v: f32) -> Self {
        self.raw(&v.to_le_bytes())
    }
    fn f64(self, v: f64) -> Self {
        self.raw(&v.to_le_bytes())
    }
}

fn same_bits(a: &[u8], b: &[u8]) {
    assert_eq!(a.len(), b.len(), "length: got {} want {}", a.len(), b.len());
    assert_eq!(a, b);
}

fn controls() -> [f32; 12] {
    let mut c = [f32::NAN; 12];
    c[0] = 0.25;
    c[1] = 0.5;
    c[2] = 1.0;
    c[3] = 0.0;
    c
}

fn actuator_motors_bytes(c: &[f32; 12]) -> Vec<u8> {
    let mut s = Sample::new()
        .at(0)
        .u64(0)
        .at(8)
        .u64(0)
        .at(16)
        .u16(0)
        .pad(2)
        .at(20);
    for &x in c {
        s = s.f32(x);
    }
    s.at(68).0
}

#[test]
fn actuator_motors_is_72_bytes_in_every_release() {
    let want = actuator_motors_bytes(&controls());
    assert_eq!(want.len(), 72);
    for r in Release::ALL {
        let got = wire::actuator_motors(r, &controls());
        same_bits(&got, &want);
        assert_eq!(message_info(r, "ActuatorMotors").unwrap().cdr_size + 4, 72);
    }
    // Decode the hand-made bytes (NaN compared by bits).
    let m: v1_18::ActuatorMotors = wire::decode(Release::V1_18, "ActuatorMotors", &want).unwrap();
    for (a, b) in m.control.iter().zip(controls()) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
}

#[test]
fn offboard_control_mode_direct_actuator() {
    // timestamp, then position, velocity, acceleration, attitude, body_rate,
    // thrust_and_torque, direct_actuator: 19 bytes.
    let want = Sample::new()
        .u64(0)
        .at(8)
        .raw(&[0, 0, 0, 0, 0, 0, 1])
        .at(15)
        .0;
    for r in Release::ALL {
        same_bits(&wire::offboard_direct_actuator(r), &want);
        let m: v1_16::OffboardControlMode = wire::decode(r, "OffboardControlMode", &want).unwrap();
        assert!(m.direct_actuator && !m.position && !m.body_rate);
    }
}

#[test]
fn vehicle_command_arm_from_external() {
    let c = wire::Command {
        command: 400,
        param1: 1.0,
        param2: 0.0,
        target_system: 1,
        target_component: 1,
        source_system: 1,
        source_component: 191,
        from_external: true,
    };
    let want = Sample::new()
        .u64(0)
        .at(8)
        .f32(1.0)
        .f32(0.0)
        .f32(0.0)
        .f32(0.0)
        .at(24)
        .f64(0.0)
        .f64(0.0)
        .at(40)
        .f32(0.0)
        .u32(400)
        .at(48)
        .u8(1) // target_system
        .u8(1) // target_component
        .u8(1) // source_system
        .pad(1)
        .at(52)
        .u16(191) // source_component (uint16 since 1.15)
        .u8(0) // confirmation
        .u8(1) // from_external
        .at(56)
        .0;
    assert_eq!(want.len(), 60);
    for r in Release::ALL {
        same_bits(&wire::vehicle_command(r, &c), &want);
    }
    let m: v1_17::VehicleCommand = wire::decode(Release::V1_17, "VehicleCommand", &want).unwrap();
    assert_eq!(
        (m.command, m.source_component, m.from_external),
        (400, 191, true)
    );
}

#[test]
fn vehicle_command_ack_decodes_in_every_release() {
    let bytes = Sample::new()
        .u64(123_456)
        .at(8)
        .u32(176) // command
        .u8(0) // result ACCEPTED
        .u8(0) // result_param1
        .pad(2)
        .at(16)
        .raw(&(-7i32).to_le_bytes()) // result_param2
        .u8(1) // target_system
        .pad(1)
        .at(22)
        .u16(191) // target_component
        .u8(1) // from_external
        .at(25)
        .0;
    for r in Release::ALL {
        assert_eq!(
            wire::decode_vehicle_command_ack(r, &bytes).unwrap(),
            wire::Ack {
                timestamp_us: 123_456,
                command: 176,
                result: 0,
                target_system: 1,
                target_component: 191
            },
            "{r}"
        );
    }
}

/// vehicle_status with arming_state, nav_state and failsafe at their hand-computed offsets.
fn status_bytes(size: usize, nav_state_at: usize, failsafe_at: usize) -> Vec<u8> {
    let mut b = Sample::new().u64(42).at(8).pad(size).0;
    b.truncate(4 + size);
    b[4 + 24] = 2; // arming_state ARMED, after three uint64
    b[4 + nav_state_at] = 14;
    b[4 + nav_state_at - 1] = 3; // nav_state_user_intention: must not be read as nav_state
    b[4 + failsafe_at] = 1;
    b
}

#[test]
fn vehicle_status_per_release_layout() {
    // 1.15: nav_state_timestamp at 32 (after 3 bytes + 5 padding), nav_state 41, masks at
    // 44 and 48, failure_detector_status 52, hil_state 54, vehicle_type 55, failsafe 56.
    // 1.16/1.17: executor_in_charge at 42, same offsets otherwise, 2 bools fewer at the end.
    // 1.18: + nav_state_display 43, accepts_offboard_setpoints 44, masks at 48 and 52,
    // no failure_detector_status: failsafe at 58.
    let cases = [
        (Release::V1_15, 82, 56),
        (Release::V1_16, 80, 56),
        (Release::V1_17, 80, 56),
        (Release::V1_18, 83, 58),
    ];
    for (r, size, failsafe_at) in cases {
        assert_eq!(
            message_info(r, "VehicleStatus").unwrap().cdr_size,
            size,
            "{r}"
        );
        let b = status_bytes(size, 41, failsafe_at);
        assert_eq!(
            wire::decode_vehicle_status(r, &b).unwrap(),
            wire::Status {
                timestamp_us: 42,
                nav_state: 14,
                arming_state: 2,
                failsafe: true
            },
            "{r}"
        );
        let short = &b[..b.len() - 1];
        let err = wire::decode_vehicle_status(r, short)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("VehicleStatus") && err.contains(r.as_str()),
            "{err}"
        );
    }
}

#[test]
fn vehicle_control_mode_lost_fields_in_1_18() {
    // 1.15..1.17: armed 8, ... offboard 12, ..., acceleration 17, attitude 18, rates 19,
    // allocation 20, termination 21, source_id 22 (23 bytes). 1.18: no acceleration,
    // termination or source_id: allocation at 19 (20 bytes).
    for (r, size, allocation_at) in [
        (Release::V1_15, 23, 20),
        (Release::V1_16, 23, 20),
        (Release::V1_17, 23, 20),
        (Release::V1_18, 20, 19),
    ] {
        let mut b = Sample::new().u64(7).pad(size - 8).0;
        b[4 + 8] = 1; // flag_armed
        b[4 + 12] = 1; // flag_control_offboard_enabled
        b[4 + allocation_at] = 1;
        let m = wire::decode_vehicle_control_mode(r, &b).unwrap();
        assert_eq!(
            m,
            wire::ControlMode {
                timestamp_us: 7,
                armed: true,
                offboard_enabled: true,
                allocation_enabled: true
            },
            "{r}"
        );
        b[4 + allocation_at] = 0;
        b[4 + allocation_at - 1] = 1; // the neighbour (rates) must not be read as allocation
        assert!(
            !wire::decode_vehicle_control_mode(r, &b)
                .unwrap()
                .allocation_enabled,
            "{r}"
        );
    }
}

#[test]
fn message_format_request_and_response() {
    let topic = b"/fmu/out/vehicle_status";
    let mut name = [0u8; 50];
    name[..topic.len()].copy_from_slice(topic);
    let want = Sample::new().u64(0).at(8).u16(1).at(10).raw(&name).at(60).0;
    assert_eq!(want.len(), 64);
    same_bits(
        &wire::message_format_request(Release::V1_15, "/fmu/out/vehicle_status").unwrap(),
        &want,
    );
    assert!(wire::message_format_request(Release::V1_15, &"x".repeat(50)).is_err());

    let resp = Sample::new()
        .u64(9)
        .u16(1)
        .raw(&name)
        .at(60)
        .u8(1)
        .pad(3)
        .at(64)
        .u32(0xdead_beef)
        .at(68)
        .0;
    assert_eq!(resp.len(), 72);
    for r in Release::ALL {
        let got = wire::decode_message_format_response(r, &resp).unwrap();
        assert_eq!(
            got,
            wire::FormatResponse {
                protocol_version: 1,
                topic_name: "/fmu/out/vehicle_status".into(),
                success: true,
                message_hash: 0xdead_beef
            }
        );
    }
}

#[test]
fn rejects_big_endian_and_short_samples_naming_the_message() {
    let mut b = actuator_motors_bytes(&controls());
    b[1] = 0x00; // CDR_BE
    let err =
        wire::decode::<v1_15::ActuatorMotors>(Release::V1_15, "ActuatorMotors", &b).unwrap_err();
    assert!(err.to_string().contains("ActuatorMotors"), "{err}");
    let err = wire::decode::<v1_15::ActuatorMotors>(Release::V1_15, "ActuatorMotors", &b[..71])
        .unwrap_err();
    assert!(
        err.to_string().contains("71 bytes") && err.to_string().contains("need 72"),
        "{err}"
    );
}

/// The encoder's size of every generated struct equals the size PX4's padding rule gives
/// (computed by the generator): cdr-encoding and PX4 align the same way.
macro_rules! sizes {
    ($release:expr, $m:ident, [$($t:ident),*]) => {
        $(
            let info = message_info($release, stringify!($t)).unwrap();
            let bytes = wire::encode(&$m::$t::default());
            assert_eq!(bytes.len(), 4 + info.cdr_size, "{} {}", stringify!($t), $release);
            let _: $m::$t = wire::decode($release, stringify!($t), &bytes).unwrap();
        )*
    };
}

#[test]
fn every_struct_encodes_to_px4s_size() {
    macro_rules! all {
        ($r:expr, $m:ident) => {
            sizes!(
                $r,
                $m,
                [
                    ActuatorMotors,
                    OffboardControlMode,
                    VehicleCommand,
                    VehicleCommandAck,
                    VehicleStatus,
                    VehicleControlMode,
                    VehicleOdometry,
                    VehicleAttitude,
                    SensorCombined,
                    VehicleAngularVelocity,
                    VehicleAcceleration,
                    FailsafeFlags,
                    FailureDetectorStatus,
                    MessageFormatRequest,
                    MessageFormatResponse
                ]
            )
        };
    }
    all!(Release::V1_15, v1_15);
    all!(Release::V1_16, v1_16);
    all!(Release::V1_17, v1_17);
    all!(Release::V1_18, v1_18);
}
