//! Point reduction for drawing: a 5 ms tick gives 12 000 rows per minute,
//! far more than a figure has pixels across.

/// Most points drawn for one line.
pub const MAX_POINTS_PER_LINE: usize = 4000;

/// Splits `(t[i], y[i])` into runs of finite points (a non-finite value
/// breaks the line) and reduces each run to at most its share of
/// `max_points` with min/max bucketing, so spikes survive decimation.
/// Every run keeps its first and last point.
pub fn line_segments(t: &[f64], y: &[f64], max_points: usize) -> Vec<Vec<(f64, f64)>> {
    let n = t.len().min(y.len());
    let finite = |i: usize| t[i].is_finite() && y[i].is_finite();
    let mut runs: Vec<(usize, usize)> = Vec::new();
    let mut start = None;
    for i in 0..n {
        match (finite(i), start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                runs.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        runs.push((s, n));
    }
    let total: usize = runs.iter().map(|(a, b)| b - a).sum();
    let max_points = max_points.max(4);
    runs.into_iter()
        .map(|(a, b)| {
            let len = b - a;
            let budget = if total <= max_points {
                len
            } else {
                (max_points * len / total).max(2)
            };
            min_max(&t[a..b], &y[a..b], budget)
        })
        .collect()
}

/// Min/max bucketing of one finite run to at most `budget` points (>= 2).
fn min_max(t: &[f64], y: &[f64], budget: usize) -> Vec<(f64, f64)> {
    let n = t.len();
    if n <= budget.max(2) {
        return t.iter().copied().zip(y.iter().copied()).collect();
    }
    // First and last are kept; the inner points go into buckets of two each.
    let inner = n - 2;
    let buckets = ((budget.max(2) - 2) / 2).max(1);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    out.push((t[0], y[0]));
    for b in 0..buckets {
        let lo = 1 + b * inner / buckets;
        let hi = 1 + (b + 1) * inner / buckets;
        if lo >= hi {
            continue;
        }
        let (mut imin, mut imax) = (lo, lo);
        for i in lo..hi {
            if y[i] < y[imin] {
                imin = i;
            }
            if y[i] > y[imax] {
                imax = i;
            }
        }
        let (first, second) = if imin <= imax {
            (imin, imax)
        } else {
            (imax, imin)
        };
        out.push((t[first], y[first]));
        if second != first {
            out.push((t[second], y[second]));
        }
    }
    out.push((t[n - 1], y[n - 1]));
    out
}

/// Indices `0, k, 2k, ..., n-1` with at most about `max_points` entries
/// (uniform stride, for paths where no single coordinate dominates).
pub fn stride_indices(n: usize, max_points: usize) -> Vec<usize> {
    if n == 0 {
        return Vec::new();
    }
    let step = n.div_ceil(max_points.max(2)).max(1);
    let mut idx: Vec<usize> = (0..n).step_by(step).collect();
    if idx.last() != Some(&(n - 1)) {
        idx.push(n - 1);
    }
    idx
}

/// Finite min and max of all values, padded by `pad` of the span; a flat or
/// empty range is widened so that the axis still has a span.
pub fn padded_range<'a>(values: impl IntoIterator<Item = &'a f64>, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in values {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if lo > hi {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(hi.abs()).max(1.0) {
        let half = (0.1 * lo.abs()).max(0.5);
        return (lo - half, hi + half);
    }
    (lo - pad * span, hi + pad * span)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_lines_are_kept_whole() {
        let t = [0.0, 1.0, 2.0];
        let y = [3.0, 4.0, 5.0];
        assert_eq!(
            line_segments(&t, &y, 4000),
            vec![vec![(0.0, 3.0), (1.0, 4.0), (2.0, 5.0)]]
        );
    }

    #[test]
    fn long_lines_are_capped_and_keep_spikes_and_ends() {
        let n = 100_000;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.005).collect();
        let mut y = vec![0.0; n];
        y[54_321] = 7.0;
        y[12_345] = -3.0;
        let segs = line_segments(&t, &y, 4000);
        assert_eq!(segs.len(), 1);
        let s = &segs[0];
        assert!(s.len() <= 4000, "{} points", s.len());
        assert_eq!(s[0], (t[0], 0.0));
        assert_eq!(*s.last().unwrap(), (t[n - 1], 0.0));
        assert!(s.contains(&(t[54_321], 7.0)));
        assert!(s.contains(&(t[12_345], -3.0)));
        assert!(s.windows(2).all(|w| w[0].0 < w[1].0), "time order kept");
    }

    #[test]
    fn non_finite_values_break_the_line() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        let y = [1.0, 2.0, f64::NAN, 4.0, 5.0];
        assert_eq!(
            line_segments(&t, &y, 4000),
            vec![vec![(0.0, 1.0), (1.0, 2.0)], vec![(3.0, 4.0), (4.0, 5.0)]]
        );
    }

    #[test]
    fn stride_keeps_last() {
        assert_eq!(stride_indices(10, 4), vec![0, 3, 6, 9]);
        assert_eq!(stride_indices(11, 4), vec![0, 3, 6, 9, 10]);
        assert_eq!(stride_indices(3, 4000), vec![0, 1, 2]);
        assert!(stride_indices(100_000, 4000).len() <= 4001);
    }

    #[test]
    fn ranges_are_padded_and_never_flat() {
        assert_eq!(padded_range(&[0.0, 10.0], 0.05), (-0.5, 10.5));
        assert_eq!(padded_range(&[2.0, 2.0], 0.05), (1.5, 2.5));
        assert_eq!(padded_range(&[f64::NAN], 0.05), (-1.0, 1.0));
    }
}
