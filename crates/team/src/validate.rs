//! Parsing and validation of a team file. Every rule adds to one list of diagnostics, so a
//! broken file reports all its errors in one run.

use nalgebra::Vector2;
use serde::de::DeserializeOwned;

use crate::config::{
    DesignConfig, FailsafeAction, FailsafeConfig, FlightConfig, PayloadConfig, PidTuning,
    RobotConfig, RobotTypeConfig, TeamConfig,
};
use crate::diagnostics::{Diagnostic, FieldPath, Severity, SourceMap};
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
    const KNOWN: [&str; 8] = [
        "name",
        "payload",
        "robot_type",
        "robot",
        "design",
        "flight",
        "pid",
        "failsafe",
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

/// Field-level rules that need no model.
fn check_fields(c: &TeamConfig, diags: &mut Vec<Diagnostic>) {
    let mut err =
        |path: &str, msg: String| diags.push(Diagnostic::error(FieldPath::parse(path), msg));

    // payload
    if !(c.payload.mass > 0.0 && c.payload.mass.is_finite()) {
        err(
            "payload.mass",
            format!("must be a positive mass in kg, got {}", c.payload.mass),
        );
    }
    if c.payload
        .inertia
        .iter()
        .any(|&j| !(j > 0.0 && j.is_finite()))
    {
        err(
            "payload.inertia",
            format!(
                "every diagonal entry must be positive, got {:?}",
                c.payload.inertia
            ),
        );
    }
    if c.payload.com.iter().any(|v| !v.is_finite()) {
        err("payload.com", "must be finite".into());
    }

    // robot types
    for (k, t) in c.robot_types.iter().enumerate() {
        let p = |f: &str| format!("robot_type[{k}].{f}");
        if c.robot_types[..k].iter().any(|o| o.name == t.name) {
            err(
                &p("name"),
                format!("robot type `{}` is defined twice", t.name),
            );
        }
        if !(t.max_thrust > 0.0 && t.max_thrust.is_finite()) {
            err(
                &p("max_thrust"),
                format!("must be positive, got {}", t.max_thrust),
            );
        }
        if !(t.min_thrust >= 0.0 && t.min_thrust < t.max_thrust) {
            err(
                &p("min_thrust"),
                format!(
                    "must be in [0, max_thrust = {}), got {}",
                    t.max_thrust, t.min_thrust
                ),
            );
        }
        if !(t.c_q > 0.0 && t.c_q.is_finite()) {
            err(&p("c_q"), format!("must be positive, got {}", t.c_q));
        }
        if !(t.motor_time_constant > 0.0 && t.motor_time_constant.is_finite()) {
            err(
                &p("motor_time_constant"),
                format!("must be positive, got {}", t.motor_time_constant),
            );
        }
        if !(0.0..=1.0).contains(&t.thrust_curve.thr_mdl_fac) {
            err(
                &p("thrust_curve.thr_mdl_fac"),
                format!("must be in [0, 1], got {}", t.thrust_curve.thr_mdl_fac),
            );
        }
    }

    // robots
    if c.robots.is_empty() {
        err("robot", "the team has no robot".into());
    }
    for (k, r) in c.robots.iter().enumerate() {
        let p = |f: &str| format!("robot[{k}].{f}");
        if c.robots[..k].iter().any(|o| o.id == r.id) {
            err(&p("id"), format!("robot id {} is used twice", r.id));
        }
        if c.robots[..k].iter().any(|o| o.channel == r.channel) {
            err(
                &p("channel"),
                format!("actuator channel {} is used twice", r.channel),
            );
        }
        if !c.robot_types.iter().any(|t| t.name == r.robot_type) {
            let names: Vec<&str> = c.robot_types.iter().map(|t| t.name.as_str()).collect();
            err(
                &p("type"),
                format!(
                    "unknown robot type `{}`, defined are: {}",
                    r.robot_type,
                    names.join(", ")
                ),
            );
        }
        if !(1..=4).contains(&r.quadrant) {
            err(
                &p("quadrant"),
                format!(
                    "must be 1..4 (Q1 +x+y, Q2 -x+y, Q3 -x-y, Q4 +x-y), got {}",
                    r.quadrant
                ),
            );
        } else {
            let (sx, sy) = quadrant_signs(r.quadrant);
            if r.position[0] * sx <= 0.0 || r.position[1] * sy <= 0.0 {
                err(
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
            err(
                &p("direction"),
                format!("must be +1 or -1, got {}", r.direction),
            );
        }
        if r.position.iter().any(|v| !v.is_finite()) {
            err(&p("position"), "must be finite".into());
        }
    }

    // quadrants (sec. 4.1.1)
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
                err(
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
                err(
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
                err(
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
        err(
            "robot",
            format!(
                "the quadrants' rotation directions {present:?} need at least one +1 and one -1, or yaw is uncontrollable (sec. 4.1.1)"
            ),
        );
    }

    // design
    let d = &c.design;
    let [m1, m2] = d.mass_range;
    if !(m1 > 0.0 && m1.is_finite() && m2.is_finite()) {
        err(
            "design.mass_range",
            format!("masses must be positive, got [{m1}, {m2}]"),
        );
    } else if m1 > m2 {
        err(
            "design.mass_range",
            format!("m1 = {m1} is larger than m2 = {m2}"),
        );
    }
    if d.com_range.is_empty() {
        err("design.com_range", "needs at least one vertex".into());
    }
    for (k, v) in d.com_range.iter().enumerate() {
        if c.design.com_range[..k].contains(v) {
            err(
                &format!("design.com_range[{k}]"),
                format!("vertex {v:?} is repeated"),
            );
        }
    }
    let [t1, t2, t3] = d.tau;
    if !(t1 > 0.0 && t2 > t1 && t3 > 0.0 && t2.is_finite() && t3.is_finite()) {
        err(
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
        if v.iter().any(|x| !x.is_finite()) {
            err(
                &format!("design.{name}"),
                format!("must be finite, got {v:?}"),
            );
        } else if v[lead] == 0.0 {
            err(
                &format!("design.{name}"),
                format!(
                    "{name}{lead} = 0 makes Dhat (eq. out4_0) singular, so GD + (GD)^T > 0 cannot hold"
                ),
            );
        }
    }
    if !(d.k_low > 0.0 && d.k_high >= d.k_low && d.k_high.is_finite()) {
        err(
            "design.k_high",
            format!(
                "need 0 < k_low <= k_high (eq. sw_gain), got k_low = {}, k_high = {}",
                d.k_low, d.k_high
            ),
        );
    }
    if !(d.lmi_margin > 0.0 && d.lmi_margin < 1.0) {
        err(
            "design.lmi_margin",
            format!("must be in (0, 1), got {}", d.lmi_margin),
        );
    }
    if d.robot_offset_tolerance.is_nan() || d.robot_offset_tolerance < 0.0 {
        err(
            "design.robot_offset_tolerance",
            format!("must be non-negative, got {}", d.robot_offset_tolerance),
        );
    }

    if let Some(p) = &c.pid {
        if p.bandwidth.iter().any(|&w| !(w > 0.0 && w.is_finite())) {
            err(
                "pid.bandwidth",
                format!("every bandwidth must be positive, got {:?}", p.bandwidth),
            );
        }
        if !(p.separation > 1.0 && p.integral_ratio > 0.0) {
            err(
                "pid.separation",
                format!(
                    "need separation > 1 and integral_ratio > 0, got {} and {}",
                    p.separation, p.integral_ratio
                ),
            );
        }
    }

    // flight
    let f = &c.flight;
    if !(f.g > 0.0 && f.g.is_finite()) {
        err("flight.g", format!("must be positive, got {}", f.g));
    }
    if !(f.control_period > 0.0 && f.control_period < 1.0) {
        err(
            "flight.control_period",
            format!("must be in (0, 1) s, got {}", f.control_period),
        );
    } else if !(f.u0_cutoff_hz > 0.0 && f.u0_cutoff_hz < 0.5 / f.control_period) {
        err(
            "flight.u0_cutoff_hz",
            format!(
                "must be in (0, {}) Hz (below Nyquist of the control period), got {}",
                0.5 / f.control_period,
                f.u0_cutoff_hz
            ),
        );
    }
    if let Some(m) = f.u0_design_mass {
        if !(m > 0.0 && m.is_finite()) {
            err(
                "flight.u0_design_mass",
                format!("must be positive, got {m}"),
            );
        }
    }
    check_failsafe(&c.failsafe, c.flight.control_period, &mut err);
}

/// `[failsafe]`: positive, finite times; a quadrant loss cannot be flown on.
fn check_failsafe(f: &FailsafeConfig, control_period: f64, err: &mut impl FnMut(&str, String)) {
    let positive = [
        ("failsafe.mocap_hold", f.mocap_hold),
        ("failsafe.pose_hold", f.pose_hold),
        ("failsafe.px4_timeout", f.px4_timeout),
        ("failsafe.gcs_timeout", f.gcs_timeout),
        ("failsafe.descent_rate", f.descent_rate),
        ("failsafe.land_height", f.land_height),
    ];
    for (path, v) in positive {
        if !(v > 0.0 && v.is_finite()) {
            err(path, format!("must be positive and finite, got {v}"));
        }
    }
    if !(f.max_input_age >= control_period && f.max_input_age.is_finite()) {
        err(
            "failsafe.max_input_age",
            format!(
                "must be at least one control period ({control_period} s), got {}",
                f.max_input_age
            ),
        );
    }
    if !(f.max_tilt_deg > 0.0 && f.max_tilt_deg <= 90.0) {
        err(
            "failsafe.max_tilt_deg",
            format!("must be in (0, 90] deg, got {}", f.max_tilt_deg),
        );
    }
    if !f.ground_z.is_finite() {
        err(
            "failsafe.ground_z",
            format!("must be finite, got {}", f.ground_z),
        );
    }
    if f.quadrant_action == FailsafeAction::Continue {
        err(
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
