//! Axis ranges that make figures honest to read: a secondary axis whose zero sits on the
//! primary axis' zero, and 3-D boxes with one scale on every axis.

/// Widens `left` and `right` (each `(lo, hi)` with `lo < hi`) so that both contain 0 and 0
/// sits at the same height on both axes: a yaw of 0 lines up with a position of 0, so a
/// reader who compares the two curves is not misled by an offset between the axes.
///
/// Each range is only ever widened (its data stays inside); the one whose zero is lower is
/// extended downwards or upwards as needed.
pub fn align_zero(left: (f64, f64), right: (f64, f64)) -> ((f64, f64), (f64, f64)) {
    let with_zero = |(lo, hi): (f64, f64)| (lo.min(0.0), hi.max(0.0));
    let (mut l, mut r) = (with_zero(left), with_zero(right));
    // Height of zero as a fraction of the axis, from the bottom.
    let frac = |(lo, hi): (f64, f64)| -lo / (hi - lo);
    let (fl, fr) = (frac(l), frac(r));
    if (fl - fr).abs() < 1e-12 {
        return (l, r);
    }
    // Raise the lower zero to the higher one by extending that axis' bottom; where the
    // higher zero is at the very top (an axis that is all negative), extend the other's
    // top instead.
    let raise = |(lo, hi): (f64, f64), f: f64| -> (f64, f64) {
        if f >= 1.0 {
            (lo, hi)
        } else {
            (lo.min(-f * hi / (1.0 - f)), hi)
        }
    };
    let lower = |(lo, hi): (f64, f64), f: f64| -> (f64, f64) {
        if f <= 0.0 {
            (lo, hi)
        } else {
            (lo, hi.max(-lo * (1.0 - f) / f))
        }
    };
    if fl <= 0.0 && fr >= 1.0 {
        // All positive on the left, all negative on the right: zero in the middle of both.
        return ((-l.1, l.1), (r.0, -r.0));
    }
    if fr <= 0.0 && fl >= 1.0 {
        return ((l.0, -l.0), (-r.1, r.1));
    }
    if fl < fr {
        if fr < 1.0 {
            l = raise(l, fr);
        } else {
            r = lower(r, fl);
        }
    } else if fl < 1.0 {
        r = raise(r, fl);
    } else {
        l = lower(l, fr);
    }
    (l, r)
}

/// Three ranges of one common span, each centred on its own data, so that one metre is
/// the same length on every axis of a 3-D figure (a 0.45 m dip does not look like an
/// 11 m swing).
pub fn equal_spans(ranges: [(f64, f64); 3]) -> [(f64, f64); 3] {
    let span = ranges.iter().map(|(lo, hi)| hi - lo).fold(0.0, f64::max);
    ranges.map(|(lo, hi)| {
        let mid = 0.5 * (lo + hi);
        (mid - 0.5 * span, mid + 0.5 * span)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zero_height((lo, hi): (f64, f64)) -> f64 {
        -lo / (hi - lo)
    }

    fn contains(outer: (f64, f64), inner: (f64, f64)) -> bool {
        outer.0 <= inner.0 + 1e-12 && outer.1 >= inner.1 - 1e-12
    }

    #[test]
    fn zero_lines_up_and_data_stays_inside() {
        let cases = [
            ((-12.0, 9.0), (-0.33, 0.15)),
            ((-1.0, 3.0), (-0.3, 0.01)),
            ((0.5, 3.0), (-0.3, 0.1)),
            ((-3.0, -1.0), (-0.1, 0.2)),
            ((-1.0, 1.0), (-2.0, 2.0)),
            ((1.0, 2.0), (3.0, 4.0)),
            ((1.0, 2.0), (-3.0, -1.0)),
            ((-2.0, -1.0), (0.5, 4.0)),
            ((-2.0, 5.0), (-3.0, -1.0)),
        ];
        for (left, right) in cases {
            let (l, r) = align_zero(left, right);
            assert!(contains(l, left) && contains(r, right), "{l:?} {r:?}");
            assert!(
                (zero_height(l) - zero_height(r)).abs() < 1e-9,
                "{left:?} {right:?} -> {l:?} {r:?}"
            );
        }
    }

    #[test]
    fn aligned_ranges_are_left_alone() {
        assert_eq!(
            align_zero((-1.0, 1.0), (-0.2, 0.2)),
            ((-1.0, 1.0), (-0.2, 0.2))
        );
    }

    #[test]
    fn spans_are_equal_and_centred() {
        let [x, y, z] = equal_spans([(0.0, 10.0), (-1.0, 1.0), (1.8, 2.2)]);
        assert_eq!(x, (0.0, 10.0));
        assert_eq!(y, (-5.0, 5.0));
        assert!((z.0 + 3.0).abs() < 1e-12 && (z.1 - 7.0).abs() < 1e-12);
    }
}
