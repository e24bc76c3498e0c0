//! The shim's PX4 face over real UDP on 127.0.0.1, as a ground station sees it: the
//! parameter protocol changes what the shim does, AUTOPILOT_VERSION on request, and a
//! ground-station link can neither drive the motors nor put the vehicle in OFFBOARD.

mod common;

use std::time::Duration;

use common::*;
use link::autopilot::{self, ParamValue};
use link::mav::{self, MavMessage};
use link::{Command, CommandResult, Endpoint, Link};
use sitl::SitlOptions;

const GCS: Endpoint = Endpoint::new(255, 190);
const WAIT: Duration = Duration::from_secs(5);

/// The next message `pick` accepts, within [`WAIT`].
async fn next<T>(link: &Link, mut pick: impl FnMut(&MavMessage) -> Option<T>) -> T {
    tokio::time::timeout(WAIT, async {
        loop {
            let (_, msg) = link.recv().await.unwrap();
            if let Some(t) = pick(&msg) {
                return t;
            }
        }
    })
    .await
    .expect("the shim answers in time")
}

async fn command(link: &Link, c: Command) -> CommandResult {
    link.send(&link::encode::command_long(PX4, c).unwrap())
        .await
        .unwrap();
    let id = c.id();
    next(link, |m| match m {
        MavMessage::COMMAND_ACK(a) if a.command as u16 == id => {
            Some(CommandResult::from_raw(a.result as u8))
        }
        _ => None,
    })
    .await
}

async fn set_param(link: &Link, name: &str, value: ParamValue) -> ParamValue {
    let (param_value, param_type) = value.to_wire();
    let set = MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
        param_value,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
        param_type,
    });
    link.send(&set).await.unwrap();
    next(link, |m| match m {
        MavMessage::PARAM_VALUE(p) if autopilot::param_name(&p.param_id.into()) == name => {
            ParamValue::from_wire(p.param_value, p.param_type)
        }
        _ => None,
    })
    .await
}

/// Motor messages for every channel at half command, 50 Hz, from the ground station.
async fn stream_motors(link: std::sync::Arc<Link>) {
    let mut t_us = 0;
    loop {
        let msg = MavMessage::HIL_ACTUATOR_CONTROLS(mav::HIL_ACTUATOR_CONTROLS_DATA {
            time_usec: t_us,
            controls: [0.5; 16],
            ..Default::default()
        });
        let _ = link.send(&msg).await;
        t_us += 20_000;
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ground_station_sets_params_but_cannot_take_the_vehicle_over() {
    let dir = temp_dir("px4-face");
    let scenario = short_scenario(&dir, 1.0);
    let (offboard_port, gcs_port) = (free_port(), free_port());
    // Something listens on the offboard port, but never streams.
    let _offboard = std::net::UdpSocket::bind(("127.0.0.1", offboard_port)).unwrap();
    let gcs = std::sync::Arc::new(
        Link::connect(
            &format!("udpin:127.0.0.1:{gcs_port}"),
            GCS.system,
            GCS.component,
        )
        .await
        .unwrap(),
    );
    let opts = SitlOptions {
        mavlink: vec![format!("udpout:127.0.0.1:{offboard_port}")],
        gcs: vec![format!("udpout:127.0.0.1:{gcs_port}")],
        out: Some(dir.clone()),
        rk4_step: 1e-4,
        ..SitlOptions::new(scenario)
    };
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let shim = tokio::spawn(sitl::run_full(opts, async {
        let _ = stop_rx.await;
    }));

    // The heartbeat: PX4, a multirotor (the rectangle team has 8 robots), in HOLD.
    let hb = next(&gcs, |m| match m {
        MavMessage::HEARTBEAT(h) => Some(h.clone()),
        _ => None,
    })
    .await;
    assert_eq!(hb.autopilot, mav::MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(hb.mavtype, mav::MavType::MAV_TYPE_OCTOROTOR);
    assert_eq!(hb.custom_mode, link::px4_custom_mode(4, 3), "HOLD");

    // AUTOPILOT_VERSION on MAV_CMD_REQUEST_MESSAGE, after the ACK.
    let req = MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        command: mav::MavCmd::MAV_CMD_REQUEST_MESSAGE,
        param1: 148.0,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    gcs.send(&req).await.unwrap();
    let caps = next(&gcs, |m| match m {
        MavMessage::AUTOPILOT_VERSION(v) => Some(v.capabilities),
        _ => None,
    })
    .await;
    assert!(caps.contains(mav::MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2));

    // The telemetry standard clients wait for.
    let (mut global, mut landed, mut battery) = (false, false, false);
    next(&gcs, |m| {
        match m {
            MavMessage::GLOBAL_POSITION_INT(g) => global = g.relative_alt > 0,
            MavMessage::EXTENDED_SYS_STATE(e) => {
                landed = e.landed_state == mav::MavLandedState::MAV_LANDED_STATE_ON_GROUND
            }
            MavMessage::BATTERY_STATUS(b) => battery = b.battery_remaining == 100,
            _ => {}
        }
        (global && landed && battery).then_some(())
    })
    .await;

    // The parameter protocol: the list, then SYS_FAILURE_EN 0 really refuses injection.
    gcs.send(&MavMessage::PARAM_REQUEST_LIST(
        mav::PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        },
    ))
    .await
    .unwrap();
    let mut names = Vec::new();
    next(&gcs, |m| {
        if let MavMessage::PARAM_VALUE(p) = m {
            assert_eq!(p.param_count, 3);
            names.push(autopilot::param_name(&p.param_id.into()));
        }
        (names.len() == 3).then_some(())
    })
    .await;
    assert_eq!(names, ["COM_OF_LOSS_T", "SYS_FAILURE_EN", "COM_RC_IN_MODE"]);
    let inject = Command::InjectFailure {
        instance: 0,
        off: true,
    };
    assert_eq!(
        set_param(&gcs, "SYS_FAILURE_EN", ParamValue::Int32(0)).await,
        ParamValue::Int32(0)
    );
    assert_eq!(command(&gcs, inject).await, CommandResult::Denied);
    assert_eq!(
        set_param(&gcs, "SYS_FAILURE_EN", ParamValue::Int32(1)).await,
        ParamValue::Int32(1)
    );
    // Out of range: refused, the old value echoed.
    assert_eq!(
        set_param(&gcs, "COM_OF_LOSS_T", ParamValue::Float(-1.0)).await,
        ParamValue::Float(0.5)
    );

    // A motor stream on the ground-station link does not make OFFBOARD possible.
    let streamer = tokio::spawn(stream_motors(gcs.clone()));
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(
        command(&gcs, Command::SetOffboard).await,
        CommandResult::TemporarilyRejected
    );
    // Arming in HOLD is PX4's right; the plant stays frozen (not driven).
    assert_eq!(
        command(&gcs, Command::Arm(true)).await,
        CommandResult::Accepted
    );
    let armed = next(&gcs, |m| match m {
        MavMessage::HEARTBEAT(h) => Some(h.base_mode),
        _ => None,
    })
    .await;
    assert!(armed.contains(mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    assert_eq!(
        command(&gcs, Command::Arm(false)).await,
        CommandResult::Accepted
    );
    streamer.abort();

    let _ = stop_tx.send(());
    let run = tokio::time::timeout(Duration::from_secs(10), shim)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    let r = &run.report;
    assert!(r.motor_messages.from_gcs_link >= 5, "{r:#?}");
    assert_eq!(r.motor_messages.applied, 0, "{r:#?}");
    assert_eq!(r.steps, 0, "never flown");
    // Each command went out on one socket and was answered once.
    assert_eq!(r.commands.received, 5, "{:#?}", r.commands);
    let _ = std::fs::remove_dir_all(&dir);
}
