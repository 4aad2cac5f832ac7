//! Named scenarios: the overrides that make a run comparable with a stated condition.

use super::ScenarioName;

/// What a scenario changes relative to the configuration file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scenario {
    pub name: ScenarioName,
    /// Multiplies `robot.gravity_mps2`.
    pub gravity_scale: f64,
    pub description: &'static str,
}

impl Scenario {
    pub fn named(name: ScenarioName) -> Scenario {
        match name {
            ScenarioName::Paper => Scenario {
                name,
                gravity_scale: 0.1,
                description: "gravity scaled to 0.1 (swing plane ~6 deg from horizontal, or a counterbalanced leg): \
                              the condition under which the paper's Table 1 ordering is expected",
            },
            ScenarioName::Upright => Scenario {
                name,
                gravity_scale: 1.0,
                description: "full gravity in the swing plane",
            },
        }
    }

    pub fn as_str(&self) -> &'static str {
        match self.name {
            ScenarioName::Paper => "paper",
            ScenarioName::Upright => "upright",
        }
    }
}
