//! Pure metrics over recorded samples (no plant state).
//!
//! All functions take parallel slices (`t[i]` is the time of sample `i`) and
//! return `None` when the quantity is undefined (empty input, never reached, ...).

use crate::crash::{CrashReason, sec51_rule};
use crate::plant::Measurement;
use nalgebra::Vector3;

/// First time the response reaches `fraction` of the way from `initial` to
/// `final_value`, linearly interpolated between samples. `None` if never.
pub fn crossing_time(
    t: &[f64],
    y: &[f64],
    initial: f64,
    final_value: f64,
    fraction: f64,
) -> Option<f64> {
    let span = final_value - initial;
    if span == 0.0 || !span.is_finite() {
        return None;
    }
    let mut prev: Option<(f64, f64)> = None;
    for (&ti, &yi) in t.iter().zip(y) {
        let p = (yi - initial) / span;
        if p >= fraction {
            return Some(match prev {
                None => ti,
                Some((tp, pp)) => tp + (ti - tp) * (fraction - pp) / (p - pp),
            });
        }
        prev = Some((ti, p));
    }
    None
}

/// Rise time by the 10 %-90 % rule (paper, appendix `sec_pid`): the time for the
/// response to go from 10 % to 90 % of the way from `initial` to the steady-state
/// value, taken as the final reference `final_value`. `None` if the response
/// never reaches 90 %.
pub fn rise_time(t: &[f64], y: &[f64], initial: f64, final_value: f64) -> Option<f64> {
    let t10 = crossing_time(t, y, initial, final_value, 0.1)?;
    let t90 = crossing_time(t, y, initial, final_value, 0.9)?;
    Some(t90 - t10)
}

/// Maximum Euclidean position error `|pos[i] - reference[i]|` over samples with
/// `t_from <= t[i] <= t_to`. `None` if no sample is in the window.
pub fn max_position_error(
    t: &[f64],
    pos: &[Vector3<f64>],
    reference: &[Vector3<f64>],
    t_from: f64,
    t_to: f64,
) -> Option<f64> {
    t.iter()
        .zip(pos)
        .zip(reference)
        .filter(|((ti, _), _)| **ti >= t_from && **ti <= t_to)
        .map(|((_, p), r)| (p - r).norm())
        .reduce(f64::max)
}

/// Maximum absolute error of a scalar signal over `t_from <= t <= t_to`.
pub fn max_abs_error(
    t: &[f64],
    y: &[f64],
    reference: &[f64],
    t_from: f64,
    t_to: f64,
) -> Option<f64> {
    t.iter()
        .zip(y)
        .zip(reference)
        .filter(|((ti, _), _)| **ti >= t_from && **ti <= t_to)
        .map(|((_, a), b)| (a - b).abs())
        .reduce(f64::max)
}

/// Position error of the last sample. `None` if empty.
pub fn final_position_error(pos: &[Vector3<f64>], reference: &[Vector3<f64>]) -> Option<f64> {
    let n = pos.len().min(reference.len());
    if n == 0 {
        return None;
    }
    Some((pos[n - 1] - reference[n - 1]).norm())
}

/// First sample violating the sec. 5.1 crash rules (|roll| or |pitch| > 90 deg,
/// or altitude < 0), with its reason.
pub fn crash_time(t: &[f64], z: &[f64], roll: &[f64], pitch: &[f64]) -> Option<(f64, CrashReason)> {
    let n = t.len().min(z.len()).min(roll.len()).min(pitch.len());
    (0..n).find_map(|i| sec51_rule(z[i], roll[i], pitch[i]).map(|r| (t[i], r)))
}

/// [`crash_time`] over recorded plant measurements.
pub fn crash_time_of(samples: &[Measurement]) -> Option<(f64, CrashReason)> {
    samples
        .iter()
        .find_map(|m| sec51_rule(m.position.z, m.euler.x, m.euler.y).map(|r| (m.t, r)))
}
