//! The traffic models a seeded batch can run (`--traffic`): the paper's E2 (cruising cars
//! that follow under 50 m and never change lanes; IDM time gap 1.5 s) and `interactive`, the
//! same cars with MOBIL lane changes on and an IDM time gap of 1.0 s, so that no planner is
//! tuned to one model of the others' behaviour. Both keep the seed's initial traffic, so a
//! seed is the same road and cars in both; only how they react differs.

use std::fmt;
use std::str::FromStr;

use crate::sim::scenario::Scenario;

/// A model of how the traffic behaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum TrafficModel {
    /// The paper's E2 (SPEC §7): no lane changes, IDM following under 50 m, time gap 1.5 s.
    #[default]
    Paper,
    /// MOBIL lane changes on (the scenario's MOBIL parameters: politeness 0.3, threshold
    /// 0.2 m/s², the new follower brakes at most 3 m/s², one change per car per 5 s), IDM
    /// time gap 1.0 s.
    Interactive,
}

/// IDM time gap of the interactive model \[s\].
pub const INTERACTIVE_TIME_GAP_S: f64 = 1.0;

impl TrafficModel {
    /// Every model, in table order.
    pub const ALL: [Self; 2] = [Self::Paper, Self::Interactive];

    /// The name on the command line and in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Paper => "e2",
            Self::Interactive => "interactive",
        }
    }

    /// Applies the model to a scenario (the paper's model leaves it as it is); the
    /// interactive one marks the name with `-interactive`.
    pub fn apply(self, s: &mut Scenario) {
        if self == Self::Interactive {
            s.traffic.mobil = true;
            s.traffic.idm.time_headway_s = INTERACTIVE_TIME_GAP_S;
            s.name.push_str("-interactive");
        }
    }

    /// E2 for `seed` under this model.
    pub fn e2(self, seed: u64) -> Scenario {
        let mut s = Scenario::e2(seed);
        self.apply(&mut s);
        s
    }

    /// The seeded built-in scenario `name` ([`Scenario::builtin`]; E2 for an unknown name)
    /// for `seed` under this model.
    pub fn builtin(self, name: &str, seed: u64) -> Scenario {
        let mut s = Scenario::builtin(name, seed).unwrap_or_else(|| Scenario::e2(seed));
        self.apply(&mut s);
        s
    }
}

impl fmt::Display for TrafficModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for TrafficModel {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "e2" | "paper" => Ok(Self::Paper),
            "interactive" => Ok(Self::Interactive),
            other => Err(format!(
                "invalid --traffic = {other:?}: expected `e2` (the paper's) or `interactive`"
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interactive_is_the_same_traffic_with_mobil_and_a_shorter_gap() {
        let paper = TrafficModel::Paper.e2(4);
        let inter = TrafficModel::Interactive.e2(4);
        assert_eq!(paper, Scenario::e2(4));
        assert_eq!(inter.vehicles, paper.vehicles);
        assert!(!paper.traffic.mobil && inter.traffic.mobil);
        assert_eq!(paper.traffic.idm.time_headway_s, 1.5);
        assert_eq!(inter.traffic.idm.time_headway_s, 1.0);
        assert_eq!(inter.name, "e2-seed4-interactive");
        inter.validate().unwrap();
        for m in TrafficModel::ALL {
            assert_eq!(m.as_str().parse::<TrafficModel>().unwrap(), m);
        }
        let e = "mobil".parse::<TrafficModel>().unwrap_err();
        assert!(e.contains("--traffic") && e.contains("mobil"), "{e}");
    }
}
