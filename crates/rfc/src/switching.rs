//! The switching gains of eq. (sw_gain) and the design's rule for them (docs/control.md,
//! "The k_low rule"). The certificate does not depend on them (the theorem needs only
//! `0 < k_low <= k_high`), so the gain file records them beside the certificate and a flight
//! checks that its team config flies the same pair.

use serde::{Deserialize, Serialize};

/// `k_high / k_low` of the rule: the ratio of the paper's prototype (Table proto_prm:
/// `k_high = 4.5`, `k_low = 1.5`), the one pair the paper flew on real robots. The ratio is
/// free of the scale of G and rho (which the paper does not print), unlike either gain.
pub const RULE_RATIO: f64 = 3.0;

/// How the rule is written in the gain file.
pub const RULE: &str = "k_low = k_high / 3";

/// `k_low` and `k_high` a gain file was designed with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Switching {
    /// `underline k` of eq. (sw_gain): the gain while `phi eta <= 0`, and before the u0 latch.
    pub k_low: f64,
    /// `overline k` of eq. (sw_gain): the gain while `phi eta > 0`.
    pub k_high: f64,
    /// The rule that gave `k_low` from `k_high` ([`RULE`]).
    pub rule: String,
}

impl Switching {
    /// The rule's pair for the paper's `k_high`: `k_low = k_high / RULE_RATIO`.
    pub fn by_rule(k_high: f64) -> Self {
        Switching {
            k_low: k_high / RULE_RATIO,
            k_high,
            rule: RULE.to_string(),
        }
    }

    /// The first of `design.k_low`, `design.k_high` of `team` that differs from this pair
    /// (relative 1e-9), with the config's value.
    pub fn mismatch(
        &self,
        design: &team::config::DesignConfig,
    ) -> Option<(&'static str, f64, f64)> {
        let differs = |a: f64, b: f64| (a - b).abs() > 1e-9 * a.abs().max(b.abs());
        if differs(design.k_low, self.k_low) {
            Some(("design.k_low", design.k_low, self.k_low))
        } else if differs(design.k_high, self.k_high) {
            Some(("design.k_high", design.k_high, self.k_high))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_gives_the_papers_prototype_pair() {
        let s = Switching::by_rule(4.5);
        assert!((s.k_low - 1.5).abs() < 1e-15);
        let s = Switching::by_rule(49.0);
        assert!((s.k_low - 49.0 / 3.0).abs() < 1e-15 && s.k_low <= s.k_high);
    }
}
