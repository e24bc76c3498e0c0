//! The PX4 face's parameters: a few real PX4 parameters over the MAVLink parameter
//! protocol (PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET -> PARAM_VALUE, PX4's
//! byte-wise encoding). The ones that change what the shim does are read by the shim:
//! COM_OF_LOSS_T (offboard stream timeout) and SYS_FAILURE_EN (failure injection).
//! Pure: messages in, messages out (docs/sitl.md, "Parameters").

use std::time::Duration;

use link::Endpoint;
use link::autopilot::{self, ParamValue};
use link::mav::{self, MavMessage};

/// One parameter: its name, PX4's meaning, the shim's default and the accepted range.
struct Def {
    name: &'static str,
    default: ParamValue,
    min: f64,
    max: f64,
}

/// The parameters, in index order.
const DEFS: [Def; 3] = [
    // Offboard stream timeout [s]. PX4 ships 1.0; the shim keeps its 0.5 s.
    Def {
        name: "COM_OF_LOSS_T",
        default: ParamValue::Float(0.5),
        min: 0.0,
        max: 60.0,
    },
    // Failure injection (MAV_CMD_INJECT_FAILURE) allowed. PX4 ships 0; a rehearsal exists
    // to inject failures, so the shim starts with 1.
    Def {
        name: "SYS_FAILURE_EN",
        default: ParamValue::Int32(1),
        min: 0.0,
        max: 1.0,
    },
    // Manual control input source: 0 RC, 1 MAVLink joystick, 2 and 3 both, 4 none. The
    // shim has no manual control input at all: kept and reported, 4 by default; modes
    // that need sticks are refused whatever it says.
    Def {
        name: "COM_RC_IN_MODE",
        default: ParamValue::Int32(4),
        min: 0.0,
        max: 4.0,
    },
];

/// What a parameter message asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// PARAM_VALUEs to send to the asker.
    pub values: Vec<MavMessage>,
    /// A PARAM_SET that was refused, and why (the PARAM_VALUE echoes the kept value).
    pub refused: Option<String>,
    /// A value changed (an announcement worth a log line).
    pub changed: Option<(String, ParamValue)>,
}

/// The current values.
#[derive(Debug, Clone)]
pub struct Params {
    values: Vec<ParamValue>,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            values: DEFS.iter().map(|d| d.default).collect(),
        }
    }
}

impl Params {
    fn index(name: &str) -> Option<usize> {
        DEFS.iter().position(|d| d.name == name)
    }

    pub fn get(&self, name: &str) -> Option<ParamValue> {
        Self::index(name).map(|i| self.values[i])
    }

    /// COM_OF_LOSS_T: a motor stream is live while its last message is younger.
    pub fn offboard_loss_timeout(&self) -> Duration {
        match self.get("COM_OF_LOSS_T") {
            Some(ParamValue::Float(s)) => Duration::from_secs_f32(s.max(0.0)),
            _ => crate::STREAM_TIMEOUT,
        }
    }

    /// SYS_FAILURE_EN = 1: MAV_CMD_INJECT_FAILURE is accepted.
    pub fn failure_injection_enabled(&self) -> bool {
        self.get("SYS_FAILURE_EN") == Some(ParamValue::Int32(1))
    }

    fn value(&self, i: usize) -> MavMessage {
        autopilot::param_value(DEFS[i].name, self.values[i], i as u16, DEFS.len() as u16)
    }

    /// The answer to a parameter message addressed to `me` (or broadcast); `None` for any
    /// other message.
    pub fn handle(&mut self, me: Endpoint, msg: &MavMessage) -> Option<Reply> {
        let for_me = |system, component| me.is_target(system, component);
        let reply = |values| Reply {
            values,
            refused: None,
            changed: None,
        };
        match msg {
            MavMessage::PARAM_REQUEST_LIST(d) if for_me(d.target_system, d.target_component) => {
                Some(reply((0..DEFS.len()).map(|i| self.value(i)).collect()))
            }
            MavMessage::PARAM_REQUEST_READ(d) if for_me(d.target_system, d.target_component) => {
                // param_index -1: by name.
                let i = if d.param_index >= 0 {
                    Some(d.param_index as usize).filter(|&i| i < DEFS.len())
                } else {
                    Self::index(&autopilot::param_name(&d.param_id.into()))
                };
                // PX4 stays silent about a parameter it does not have.
                Some(reply(i.map(|i| self.value(i)).into_iter().collect()))
            }
            MavMessage::PARAM_SET(d) if for_me(d.target_system, d.target_component) => {
                Some(self.set(d))
            }
            _ => None,
        }
    }

    fn set(&mut self, d: &mav::PARAM_SET_DATA) -> Reply {
        let name = autopilot::param_name(&d.param_id.into());
        let refuse = |values, why: String| Reply {
            values,
            refused: Some(format!("PARAM_SET {name}: {why}")),
            changed: None,
        };
        let Some(i) = Self::index(&name) else {
            let known: Vec<&str> = DEFS.iter().map(|d| d.name).collect();
            return refuse(
                Vec::new(),
                format!("no such parameter (the shim has {known:?})"),
            );
        };
        let def = &DEFS[i];
        let value = match ParamValue::from_wire(d.param_value, d.param_type) {
            Some(v) if std::mem::discriminant(&v) == std::mem::discriminant(&def.default) => v,
            _ => {
                let want = match def.default {
                    ParamValue::Float(_) => "REAL32",
                    ParamValue::Int32(_) => "INT32",
                };
                return refuse(
                    vec![self.value(i)],
                    format!("param_type {:?}, the parameter is {want}", d.param_type),
                );
            }
        };
        let x = match value {
            ParamValue::Float(v) => f64::from(v),
            ParamValue::Int32(v) => f64::from(v),
        };
        if !(x.is_finite() && (def.min..=def.max).contains(&x)) {
            return refuse(
                vec![self.value(i)],
                format!("value {x} outside [{}, {}]", def.min, def.max),
            );
        }
        let changed = self.values[i] != value;
        self.values[i] = value;
        Reply {
            values: vec![self.value(i)],
            refused: None,
            changed: changed.then_some((name, value)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ME: Endpoint = Endpoint::new(1, 1);

    fn set(name: &str, value: ParamValue) -> MavMessage {
        let (param_value, param_type) = value.to_wire();
        MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
            param_value,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type,
        })
    }

    fn read(name: &str, index: i16) -> MavMessage {
        MavMessage::PARAM_REQUEST_READ(mav::PARAM_REQUEST_READ_DATA {
            param_index: index,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
        })
    }

    fn value_of(msg: &MavMessage) -> (String, ParamValue, u16, u16) {
        let MavMessage::PARAM_VALUE(p) = msg else {
            panic!("{msg:?}")
        };
        let v = ParamValue::from_wire(p.param_value, p.param_type).unwrap();
        (
            autopilot::param_name(&p.param_id.into()),
            v,
            p.param_index,
            p.param_count,
        )
    }

    #[test]
    fn list_read_and_set() {
        let mut p = Params::default();
        let list = MavMessage::PARAM_REQUEST_LIST(mav::PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 0,
        });
        let all = p.handle(ME, &list).unwrap().values;
        assert_eq!(all.len(), 3);
        let names: Vec<String> = all.iter().map(|m| value_of(m).0).collect();
        assert_eq!(names, ["COM_OF_LOSS_T", "SYS_FAILURE_EN", "COM_RC_IN_MODE"]);
        assert!(
            all.iter()
                .enumerate()
                .all(|(i, m)| value_of(m).2 == i as u16 && value_of(m).3 == 3)
        );

        let by_name = p.handle(ME, &read("SYS_FAILURE_EN", -1)).unwrap().values;
        assert_eq!(value_of(&by_name[0]).1, ParamValue::Int32(1));
        let by_index = p.handle(ME, &read("", 0)).unwrap().values;
        assert_eq!(value_of(&by_index[0]).1, ParamValue::Float(0.5));
        assert!(
            p.handle(ME, &read("NO_SUCH", -1))
                .unwrap()
                .values
                .is_empty()
        );
        assert!(p.handle(ME, &read("", 3)).unwrap().values.is_empty());

        let r = p
            .handle(ME, &set("COM_OF_LOSS_T", ParamValue::Float(1.5)))
            .unwrap();
        assert_eq!(value_of(&r.values[0]).1, ParamValue::Float(1.5));
        assert_eq!(
            r.changed,
            Some(("COM_OF_LOSS_T".into(), ParamValue::Float(1.5)))
        );
        assert_eq!(p.offboard_loss_timeout(), Duration::from_secs_f32(1.5));
        p.handle(ME, &set("SYS_FAILURE_EN", ParamValue::Int32(0)))
            .unwrap();
        assert!(!p.failure_injection_enabled());
        // Not for us.
        let other = MavMessage::PARAM_REQUEST_LIST(mav::PARAM_REQUEST_LIST_DATA {
            target_system: 2,
            target_component: 1,
        });
        assert_eq!(p.handle(ME, &other), None);
    }

    #[test]
    fn bad_sets_are_refused_naming_the_parameter() {
        let mut p = Params::default();
        let r = p
            .handle(ME, &set("SYS_FAILURE_EN", ParamValue::Int32(7)))
            .unwrap();
        let why = r.refused.unwrap();
        assert!(
            why.contains("SYS_FAILURE_EN") && why.contains("[0, 1]"),
            "{why}"
        );
        assert_eq!(value_of(&r.values[0]).1, ParamValue::Int32(1), "kept");
        let r = p
            .handle(ME, &set("COM_OF_LOSS_T", ParamValue::Int32(2)))
            .unwrap();
        assert!(r.refused.unwrap().contains("REAL32"));
        let r = p
            .handle(ME, &set("COM_OF_LOSS_T", ParamValue::Float(f32::NAN)))
            .unwrap();
        assert!(r.refused.is_some());
        let r = p.handle(ME, &set("BOGUS", ParamValue::Int32(1))).unwrap();
        assert!(r.values.is_empty() && r.refused.unwrap().contains("no such parameter"));
        assert!(p.failure_injection_enabled());
        assert_eq!(p.offboard_loss_timeout(), Duration::from_millis(500));
    }
}
