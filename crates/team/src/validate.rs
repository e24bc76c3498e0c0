//! Parsing and validation of a team file. Every rule adds to one list of diagnostics, so a
//! broken file reports all its errors in one run.

use nalgebra::Vector2;
use serde::de::DeserializeOwned;

use crate::config::{
    DesignConfig, FailsafeAction, FailsafeConfig, FlightConfig, PayloadConfig, PidTuning,
    RobotConfig, RobotTypeConfig, TeamConfig,
};
use crate::diagnostics::{Diagnostic, FieldPath, Severity, SourceMap};
use crate::limits::{self, Bounds, number};
use crate::{Team, margins, model};

/// Parses, validates and resolves; on failure returns every diagnostic (errors and warnings).
pub(crate) fn load(text: &str) -> Result<(Team, Vec<Diagnostic>), Vec<Diagnostic>> {
    let map = SourceMap::new(text);
    let mut diags = Vec::new();
    let config = parse(text, &mut diags);
    if let Some(config) = &config {
        check_fields(config, &mut diags);
    }
    let team = match config {
        Some(config) if !has_errors(&diags) => {
            let team = Team::resolve(config);
            check_model(&team, &mut diags);
            Some(team)
        }
        _ => None,
    };
    map.locate(&mut diags);
    match team {
        Some(team) if !has_errors(&diags) => Ok((team, diags)),
        _ => Err(diags),
    }
}

fn has_errors(diags: &[Diagnostic]) -> bool {
    diags.iter().any(|d| d.severity == Severity::Error)
}

/// Deserializes section by section (and robot by robot), so that serde errors in several
/// places are all reported.
fn parse(text: &str, diags: &mut Vec<Diagnostic>) -> Option<TeamConfig> {
    let table: toml::Table = match toml::from_str(text) {
        Ok(t) => t,
        Err(e) => {
            let mut d = Diagnostic::error(FieldPath::root(), e.message().to_string());
            d.line = e.span().map(|s| SourceMap::new(text).line_of(s.start));
            diags.push(d);
            return None;
        }
    };
    const KNOWN: [&str; 9] = [
        "name",
        "payload",
        "robot_type",
        "robot",
        "design",
        "flight",
        "pid",
        "failsafe",
        "security",
    ];
    for key in table.keys().filter(|k| !KNOWN.contains(&k.as_str())) {
        diags.push(Diagnostic::error(
            FieldPath::root().key(key),
            format!("unknown key `{key}`, expected one of {}", KNOWN.join(", ")),
        ));
    }
    let before = diags.len();
    let name: Option<String> = section(&table, "name", diags);
    let payload: Option<PayloadConfig> = section(&table, "payload", diags);
    let robot_types: Option<Vec<RobotTypeConfig>> = array(&table, "robot_type", diags);
    let robots: Option<Vec<RobotConfig>> = array(&table, "robot", diags);
    let design: Option<DesignConfig> = section(&table, "design", diags);
    let flight: Option<FlightConfig> = match table.get("flight") {
        None => Some(FlightConfig::default()),
        Some(_) => section(&table, "flight", diags),
    };
    let pid: Option<Option<PidTuning>> = match table.get("pid") {
        None => Some(None),
        Some(_) => section(&table, "pid", diags).map(Some),
    };
    let failsafe: Option<FailsafeConfig> = match table.get("failsafe") {
        None => Some(FailsafeConfig::default()),
        Some(_) => section(&table, "failsafe", diags),
    };
    let security: Option<crate::SecurityConfig> = match table.get("security") {
        None => Some(crate::SecurityConfig::default()),
        Some(_) => section(&table, "security", diags),
    };
    if diags.len() > before {
        return None;
    }
    Some(TeamConfig {
        name: name?,
        payload: payload?,
        robot_types: robot_types?,
        robots: robots?,
        design: design?,
        flight: flight?,
        pid: pid?,
        failsafe: failsafe?,
        security: security?,
    })
}

fn section<T: DeserializeOwned>(
    table: &toml::Table,
    key: &str,
    diags: &mut Vec<Diagnostic>,
) -> Option<T> {
    let path = FieldPath::root().key(key);
    let Some(value) = table.get(key) else {
        diags.push(Diagnostic::error(path, format!("missing `{key}`")));
        return None;
    };
    deserialize(value.clone(), path, diags)
}

fn array<T: DeserializeOwned>(
    table: &toml::Table,
    key: &str,
    diags: &mut Vec<Diagnostic>,
) -> Option<Vec<T>> {
    let path = FieldPath::root().key(key);
    let Some(value) = table.get(key) else {
        diags.push(Diagnostic::error(
            path,
            format!("missing `[[{key}]]` tables"),
        ));
        return None;
    };
    let Some(items) = value.as_array() else {
        diags.push(Diagnostic::error(
            path,
            format!("`{key}` must be an array of tables `[[{key}]]`"),
        ));
        return None;
    };
    let parsed: Vec<Option<T>> = items
        .iter()
        .enumerate()
        .map(|(k, item)| deserialize(item.clone(), path.index(k), diags))
        .collect();
    parsed.into_iter().collect()
}

/// Deserializes one value; a serde error names the field it is about where the message does.
fn deserialize<T: DeserializeOwned>(
    value: toml::Value,
    path: FieldPath,
    diags: &mut Vec<Diagnostic>,
) -> Option<T> {
    match value.try_into::<T>() {
        Ok(v) => Some(v),
        Err(e) => {
            let message = e.message().trim().to_string();
            let field_path = match backticked(&message) {
                Some(field) if message.starts_with("unknown field") => path.key(field),
                _ => path,
            };
            diags.push(Diagnostic::error(field_path, message));
            None
        }
    }
}

fn backticked(message: &str) -> Option<&str> {
    let start = message.find('`')? + 1;
    let len = message[start..].find('`')?;
    Some(&message[start..start + len])
}

/// Field-level rules that need no model: every number within its plausible range
/// ([`crate::limits`]), and the rules between fields.
fn check_fields(c: &TeamConfig, diags: &mut Vec<Diagnostic>) {
    let mut f = Findings(diags);
    check_payload(&c.payload, &mut f);
    check_robot_types(&c.robot_types, &mut f);
    check_robots(c, &mut f);
    check_quadrants(c, &mut f);
    check_design(&c.design, &mut f);
    if let Some(p) = &c.pid {
        check_pid(p, &mut f);
    }
    let period_ok = check_flight(&c.flight, &mut f);
    check_failsafe(
        &c.failsafe,
        period_ok.then_some(c.flight.control_period),
        &mut f,
    );
}

/// The errors found so far, and the range checks that add to them.
struct Findings<'a>(&'a mut Vec<Diagnostic>);

impl Findings<'_> {
    fn err(&mut self, path: &str, message: String) {
        self.0
            .push(Diagnostic::error(FieldPath::parse(path), message));
    }

    /// `v` must lie in `b`; true when it does.
    fn within(&mut self, path: &str, v: f64, b: Bounds) -> bool {
        match b.violation(v) {
            None => true,
            Some(message) => {
                self.err(path, message);
                false
            }
        }
    }

    /// Every entry of `values` in `b`, each reported at `path[k]`; true when all are.
    fn all_within(&mut self, path: &str, values: &[f64], b: Bounds) -> bool {
        let mut ok = true;
        for (k, &v) in values.iter().enumerate() {
            ok &= self.within(&format!("{path}[{k}]"), v, b);
        }
        ok
    }
}

fn check_payload(p: &PayloadConfig, f: &mut Findings) {
    f.within("payload.mass", p.mass, limits::MASS);
    f.all_within("payload.inertia", &p.inertia, limits::INERTIA);
    f.all_within("payload.com", &p.com, limits::COORDINATE);
}

fn check_robot_types(types: &[RobotTypeConfig], f: &mut Findings) {
    for (k, t) in types.iter().enumerate() {
        let p = |field: &str| format!("robot_type[{k}].{field}");
        if types[..k].iter().any(|o| o.name == t.name) {
            f.err(
                &p("name"),
                format!("robot type `{}` is defined twice", t.name),
            );
        }
        f.within(&p("max_thrust"), t.max_thrust, limits::MAX_THRUST);
        if !(t.min_thrust >= 0.0 && t.min_thrust < t.max_thrust) {
            f.err(
                &p("min_thrust"),
                format!(
                    "must be in [0, max_thrust = {}) N, got {}",
                    number(t.max_thrust),
                    number(t.min_thrust)
                ),
            );
        }
        f.within(&p("c_q"), t.c_q, limits::C_Q);
        f.within(
            &p("motor_time_constant"),
            t.motor_time_constant,
            limits::MOTOR_TIME_CONSTANT,
        );
        f.within(
            &p("thrust_curve.thr_mdl_fac"),
            t.thrust_curve.thr_mdl_fac,
            limits::THR_MDL_FAC,
        );
    }
}

fn check_robots(c: &TeamConfig, f: &mut Findings) {
    if c.robots.is_empty() {
        f.err("robot", "the team has no robot".into());
    }
    if c.robots.len() > limits::MAX_ROBOTS {
        f.err(
            "robot",
            format!(
                "the team has {} robots, at most {} are supported (the flight daemon carries the failed robots as a 64-bit mask)",
                c.robots.len(),
                limits::MAX_ROBOTS
            ),
        );
    }
    for (k, r) in c.robots.iter().enumerate() {
        let p = |field: &str| format!("robot[{k}].{field}");
        if !limits::ROBOT_IDS.contains(&r.id) {
            f.err(
                &p("id"),
                format!(
                    "robot id {} is outside {}..={}: ids start at 1 because MAV_CMD_INJECT_FAILURE instance 0 means every robot",
                    r.id,
                    limits::ROBOT_IDS.start(),
                    limits::ROBOT_IDS.end()
                ),
            );
        } else if c.robots[..k].iter().any(|o| o.id == r.id) {
            f.err(&p("id"), format!("robot id {} is used twice", r.id));
        }
        if !limits::CHANNELS.contains(&r.channel) {
            f.err(
                &p("channel"),
                format!(
                    "motor channel {} is outside {}..={}, the channels of SET_ACTUATOR_CONTROL_TARGET groups 0..=255 (HIL_ACTUATOR_CONTROLS carries 0..=15)",
                    r.channel,
                    limits::CHANNELS.start(),
                    limits::CHANNELS.end()
                ),
            );
        } else if c.robots[..k].iter().any(|o| o.channel == r.channel) {
            f.err(
                &p("channel"),
                format!("actuator channel {} is used twice", r.channel),
            );
        }
        if !c.robot_types.iter().any(|t| t.name == r.robot_type) {
            let names: Vec<&str> = c.robot_types.iter().map(|t| t.name.as_str()).collect();
            f.err(
                &p("type"),
                format!(
                    "unknown robot type `{}`, defined are: {}",
                    r.robot_type,
                    names.join(", ")
                ),
            );
        }
        let placed = f.all_within(&p("position"), &r.position, limits::COORDINATE);
        if !(1..=4).contains(&r.quadrant) {
            f.err(
                &p("quadrant"),
                format!(
                    "must be 1..4 (Q1 +x+y, Q2 -x+y, Q3 -x-y, Q4 +x-y), got {}",
                    r.quadrant
                ),
            );
        } else if placed {
            let (sx, sy) = quadrant_signs(r.quadrant);
            if r.position[0] * sx <= 0.0 || r.position[1] * sy <= 0.0 {
                f.err(
                    &p("position"),
                    format!(
                        "({}, {}) is not in quadrant {} ({}x{}y)",
                        r.position[0],
                        r.position[1],
                        r.quadrant,
                        if sx > 0.0 { "+" } else { "-" },
                        if sy > 0.0 { "+" } else { "-" }
                    ),
                );
            }
        }
        if r.direction != 1 && r.direction != -1 {
            f.err(
                &p("direction"),
                format!("must be +1 or -1, got {}", r.direction),
            );
        }
    }
}

/// Sec. 4.1.1: every quadrant manned, one rotation direction per quadrant, robots near
/// their representative point, both directions present.
fn check_quadrants(c: &TeamConfig, f: &mut Findings) {
    let mut directions = [None::<i32>; 4];
    for q in 1..=4u8 {
        let members: Vec<(usize, &RobotConfig)> = c
            .robots
            .iter()
            .enumerate()
            .filter(|(_, r)| r.quadrant == q)
            .collect();
        if members.is_empty() {
            if !c.robots.is_empty() {
                f.err(
                    "robot",
                    format!("quadrant {q} has no robot; every quadrant needs at least one"),
                );
            }
            continue;
        }
        let d0 = members[0].1.direction;
        directions[usize::from(q - 1)] = Some(d0);
        for &(k, r) in &members[1..] {
            if r.direction != d0 {
                f.err(
                    &format!("robot[{k}].direction"),
                    format!(
                        "robots of quadrant {q} must all turn the same way (sec. 4.1.1): robot {} has {}, robot {} has {}",
                        members[0].1.id, d0, r.id, r.direction
                    ),
                );
            }
        }
        let rep = match c.design.representative_points {
            Some(points) => Vector2::from(points[usize::from(q - 1)]),
            None => {
                members.iter().fold(Vector2::zeros(), |a, (_, r)| {
                    a + Vector2::new(r.position[0], r.position[1])
                }) / members.len() as f64
            }
        };
        let tol = c.design.robot_offset_tolerance;
        for &(k, r) in &members {
            let off = (Vector2::new(r.position[0], r.position[1]) - rep).norm();
            if off > tol {
                f.err(
                    &format!("robot[{k}].position"),
                    format!(
                        "robot {} is {off:.3} m from quadrant {q}'s representative point ({:.3}, {:.3}); \
                     the design assumes at most design.robot_offset_tolerance = {tol} m (sec. 4.1.1)",
                        r.id, rep.x, rep.y
                    ),
                );
            }
        }
    }
    let present: Vec<i32> = directions.iter().flatten().copied().collect();
    if present.len() == 4 && !(present.contains(&1) && present.contains(&-1)) {
        f.err(
            "robot",
            format!(
                "the quadrants' rotation directions {present:?} need at least one +1 and one -1, or yaw is uncontrollable (sec. 4.1.1)"
            ),
        );
    }
}

fn check_design(d: &DesignConfig, f: &mut Findings) {
    let [m1, m2] = d.mass_range;
    if f.all_within("design.mass_range", &d.mass_range, limits::MASS) && m1 > m2 {
        f.err(
            "design.mass_range",
            format!("m1 = {m1} is larger than m2 = {m2}"),
        );
    }
    if d.com_range.is_empty() {
        f.err("design.com_range", "needs at least one vertex".into());
    }
    for (k, v) in d.com_range.iter().enumerate() {
        let path = format!("design.com_range[{k}]");
        if f.all_within(&path, v, limits::COORDINATE) && d.com_range[..k].contains(v) {
            f.err(&path, format!("vertex {v:?} is repeated"));
        }
    }
    if let Some(points) = &d.representative_points {
        for (q, p) in points.iter().enumerate() {
            f.all_within(
                &format!("design.representative_points[{q}]"),
                p,
                limits::COORDINATE,
            );
        }
    }
    f.within(
        "design.robot_offset_tolerance",
        d.robot_offset_tolerance,
        limits::ROBOT_OFFSET_TOLERANCE,
    );
    let [t1, t2, t3] = d.tau;
    let rates = f.all_within("design.tau", &[t1, t2], limits::POLE_RATE);
    let sector = f.within("design.tau[2]", t3, limits::SECTOR_TANGENT);
    if rates && sector && t2 <= t1 {
        f.err(
            "design.tau",
            format!("need 0 < tau1 < tau2 and tau3 > 0, got [{t1}, {t2}, {t3}]"),
        );
    }
    for (name, v, lead) in [
        ("c_x", &d.c_x[..], 4),
        ("c_y", &d.c_y[..], 4),
        ("c_z", &d.c_z[..], 2),
        ("c_psi", &d.c_psi[..], 2),
    ] {
        let path = format!("design.{name}");
        if f.all_within(&path, v, limits::OUTPUT_COEFFICIENT) && v[lead] == 0.0 {
            f.err(
                &path,
                format!(
                    "{name}{lead} = 0 makes Dhat (eq. out4_0) singular, so GD + (GD)^T > 0 cannot hold"
                ),
            );
        }
    }
    let low = f.within("design.k_low", d.k_low, limits::SWITCHING_GAIN);
    let high = f.within("design.k_high", d.k_high, limits::SWITCHING_GAIN);
    if low && high && d.k_high < d.k_low {
        f.err(
            "design.k_high",
            format!(
                "need 0 < k_low <= k_high (eq. sw_gain), got k_low = {}, k_high = {}",
                d.k_low, d.k_high
            ),
        );
    }
    f.within("design.lmi_margin", d.lmi_margin, limits::LMI_MARGIN);
}

fn check_pid(p: &PidTuning, f: &mut Findings) {
    f.all_within("pid.bandwidth", &p.bandwidth, limits::PID_BANDWIDTH);
    if let Some(b) = &p.paper_bandwidth {
        f.all_within("pid.paper_bandwidth", b, limits::PID_BANDWIDTH);
    }
    f.within("pid.separation", p.separation, limits::PID_SEPARATION);
    f.within(
        "pid.integral_ratio",
        p.integral_ratio,
        limits::PID_INTEGRAL_RATIO,
    );
}

/// `[flight]`; true when the control period is in range (other rules depend on it).
fn check_flight(fl: &FlightConfig, f: &mut Findings) -> bool {
    f.within("flight.g", fl.g, limits::GRAVITY);
    let period_ok = f.within(
        "flight.control_period",
        fl.control_period,
        limits::CONTROL_PERIOD,
    );
    if period_ok {
        let cutoff = Bounds {
            min: limits::MIN_U0_CUTOFF_HZ,
            max: 0.5 / fl.control_period,
            unit: "Hz",
        };
        if let Some(m) = cutoff.violation(fl.u0_cutoff_hz) {
            f.err(
                "flight.u0_cutoff_hz",
                format!("{m} (up to Nyquist of the control period)"),
            );
        }
    }
    if let Some(m) = fl.u0_design_mass {
        f.within("flight.u0_design_mass", m, limits::MASS);
    }
    period_ok
}

/// `[failsafe]`: every time, rate and height in its range; a quadrant loss cannot be flown
/// on. `control_period` is `None` when it is itself out of range.
fn check_failsafe(fs: &FailsafeConfig, control_period: Option<f64>, f: &mut Findings) {
    if let Some(period) = control_period {
        let age = Bounds {
            min: period,
            max: limits::MAX_INPUT_AGE_MAX,
            unit: "s",
        };
        if let Some(m) = age.violation(fs.max_input_age) {
            f.err(
                "failsafe.max_input_age",
                format!(
                    "{m} (one control period up to {} s)",
                    limits::MAX_INPUT_AGE_MAX
                ),
            );
        }
    }
    for (path, v, b) in [
        ("failsafe.mocap_hold", fs.mocap_hold, limits::MOCAP_HOLD),
        ("failsafe.pose_hold", fs.pose_hold, limits::POSE_HOLD),
        ("failsafe.px4_timeout", fs.px4_timeout, limits::PX4_TIMEOUT),
        ("failsafe.gcs_timeout", fs.gcs_timeout, limits::GCS_TIMEOUT),
        ("failsafe.max_tilt_deg", fs.max_tilt_deg, limits::MAX_TILT),
        (
            "failsafe.descent_rate",
            fs.descent_rate,
            limits::DESCENT_RATE,
        ),
        ("failsafe.ground_z", fs.ground_z, limits::COORDINATE),
        ("failsafe.land_height", fs.land_height, limits::LAND_HEIGHT),
    ] {
        f.within(path, v, b);
    }
    if fs.quadrant_action == FailsafeAction::Continue {
        f.err(
            "failsafe.quadrant_action",
            "must be `cut` or `descend`: a team without a quadrant has lost a moment axis"
                .to_string(),
        );
    }
}

/// `(sign x, sign y)` of a quadrant number.
fn quadrant_signs(q: u8) -> (f64, f64) {
    match q {
        1 => (1.0, 1.0),
        2 => (-1.0, 1.0),
        3 => (-1.0, -1.0),
        _ => (1.0, -1.0),
    }
}

/// Rules on the model: invertibility of [1^T/m; B_Phi], hover at m2, the worst failure.
fn check_model(team: &Team, diags: &mut Vec<Diagnostic>) {
    let design = &team.config.design;
    let nominal = Vector2::new(team.config.payload.com[0], team.config.payload.com[1]);
    let cases = std::iter::once(("payload.com".to_string(), nominal)).chain(
        design
            .com_range
            .iter()
            .enumerate()
            .map(|(k, v)| (format!("design.com_range[{k}]"), Vector2::from(*v))),
    );
    for (path, com) in cases {
        for mass in design.mass_range {
            let m = model::accel_map(team, mass, com);
            let sv = m.singular_values();
            let (hi, lo) = (sv.max(), sv.min());
            if lo.is_nan() || lo <= 1e-9 * hi {
                diags.push(Diagnostic::error(
                    FieldPath::parse(&path),
                    format!(
                        "[1^T/m; B_Phi] is singular at m = {mass} kg, COM ({:.3}, {:.3}) \
                         (condition {:.1e}); the output approximation (eq. out4_0) needs it invertible: \
                         check the representative points and directions",
                        com.x,
                        com.y,
                        hi / lo
                    ),
                ));
            }
        }
    }
    if has_errors(diags) {
        return;
    }

    let cq: Vec<f64> = team.quadrants.iter().map(|q| q.c_q).collect();
    let (lo, hi) = cq
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    if hi > 1.1 * lo {
        diags.push(Diagnostic::warning(
            FieldPath::parse("robot_type"),
            format!("the quadrants' mean c_q differ by more than 10 % ({cq:?}); sec. 4.1.1 assumes them equal"),
        ));
    }

    let margins = margins::thrust_margins(team);
    for com in &margins.negative_share_coms {
        diags.push(Diagnostic::error(
            FieldPath::parse("design.com_range"),
            format!(
                "with the COM at ({:.3}, {:.3}) hover needs a negative thrust in some quadrant: \
                 the COM range must lie inside the representative points",
                com.x, com.y
            ),
        ));
    }
    let m2 = design.mass_range[1];
    if margins.margin() < 0.0 {
        diags.push(Diagnostic::warning(
            FieldPath::parse("design.mass_range"),
            format!(
                "the team cannot hover at m2 = {m2} kg: total maximum thrust {:.1} N < weight {:.1} N (margin {:+.0} %)",
                margins.capacity,
                margins.weight,
                100.0 * margins.margin()
            ),
        ));
    }
    for (i, q) in margins.quadrants.iter().enumerate() {
        if q.margin() < 0.0 {
            diags.push(Diagnostic::warning(
                FieldPath::parse("robot"),
                format!(
                    "quadrant {} cannot carry its hover share at m2 = {m2} kg: capacity {:.1} N < share {:.1} N (margin {:+.0} %)",
                    i + 1,
                    q.capacity,
                    q.hover_share,
                    100.0 * q.margin()
                ),
            ));
        } else if q.margin_after_failure() < 0.0 {
            diags.push(Diagnostic::warning(
                FieldPath::parse("robot"),
                format!(
                    "after the worst single failure quadrant {} keeps {:.1} N, below its hover share {:.1} N at m2 = {m2} kg (margin {:+.0} %)",
                    i + 1,
                    q.capacity_after_failure,
                    q.hover_share,
                    100.0 * q.margin_after_failure()
                ),
            ));
        }
    }
}
