//! Event markers on the time axis (u0 latch, a new target, a mass or COM change, a robot
//! failure, a failsafe, a crash): where they go and how their labels avoid each other.

/// One event to mark on every time-axis figure: a vertical line at `t` with `label`.
#[derive(Debug, Clone, PartialEq)]
pub struct EventMark {
    /// Time [s], on the series' time axis.
    pub t: f64,
    /// Short text drawn beside the line ("u0 latch", "robot 7 fails").
    pub label: String,
}

impl EventMark {
    pub fn new(t: f64, label: impl Into<String>) -> Self {
        Self {
            t,
            label: label.into(),
        }
    }
}

/// Label rows for events at pixel positions `xs` (sorted or not) with label widths
/// `widths`: each label goes in the first row where it does not overlap a label already
/// placed, so labels of close events stack instead of overwriting each other. Returns the
/// row of each event, in input order.
pub(crate) fn label_rows(xs: &[i32], widths: &[u32], gap: i32) -> Vec<usize> {
    let mut order: Vec<usize> = (0..xs.len()).collect();
    order.sort_by_key(|&i| xs[i]);
    // Right end of the last label in each row.
    let mut ends: Vec<i32> = Vec::new();
    let mut rows = vec![0; xs.len()];
    for i in order {
        let (start, end) = (xs[i], xs[i] + widths[i] as i32);
        let row = match ends.iter().position(|&e| e + gap <= start) {
            Some(r) => r,
            None => {
                ends.push(i32::MIN);
                ends.len() - 1
            }
        };
        ends[row] = end;
        rows[i] = row;
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn close_labels_stack_and_far_ones_share_a_row() {
        // Two labels 10 px apart (each 50 px wide) and one far away.
        let rows = label_rows(&[100, 110, 400], &[50, 50, 50], 4);
        assert_eq!(rows, [0, 1, 0]);
        // Input order does not matter.
        let rows = label_rows(&[400, 110, 100], &[50, 50, 50], 4);
        assert_eq!(rows, [0, 1, 0]);
        // A third close one goes to a third row, a later one reuses row 0.
        let rows = label_rows(&[100, 105, 108, 160], &[50, 50, 50, 20], 4);
        assert_eq!(rows, [0, 1, 2, 0]);
    }
}
