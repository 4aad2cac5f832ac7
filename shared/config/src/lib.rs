//! rtmaster-config: schema, the embedded default, named scenarios, loading and validation, and the
//! unit conversions every other crate uses.
//!
//! Pure (serde and toml only): it sits at the bottom of the dependency graph, so every crate can
//! read the same configuration without pulling in anything else.

mod error;
mod scenario;
mod schema;
pub mod units;
mod validate;

pub use error::ConfigError;
pub use scenario::Scenario;
pub use schema::*;
pub use validate::{check_service_prefix, min_substep_ns};

use std::path::Path;

/// The default configuration, embedded in every binary (`rtmaster config --print-default`).
pub const DEFAULT_TOML: &str = include_str!("default.toml");

/// Name used in error messages for the embedded default.
pub const DEFAULT_SOURCE: &str = "<built-in default>";

impl Config {
    /// The built-in default configuration (validated; panics only if the shipped file is broken,
    /// which a unit test rules out).
    pub fn default_config() -> Config {
        Config::from_toml_str(DEFAULT_TOML, DEFAULT_SOURCE)
            .expect("embedded default config is valid")
    }

    /// Parse and validate TOML text; `source` names the file in error messages.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Config, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| ConfigError::parse(source, text, &e))?;
        let raw: toml::Table =
            toml::from_str(text).map_err(|e| ConfigError::parse(source, text, &e))?;
        validate::exact_shape(source, &raw, &cfg)?;
        cfg.validate(source)?;
        Ok(cfg)
    }

    /// Read, parse and validate a configuration file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let source = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
            file: source.clone(),
            message: e.to_string(),
        })?;
        Config::from_toml_str(&text, &source)
    }

    /// The file if given, else the built-in default.
    pub fn load_or_default(path: Option<&Path>) -> Result<Config, ConfigError> {
        match path {
            Some(p) => Config::load(p),
            None => Ok(Config::default_config()),
        }
    }

    /// Serialise back to TOML (stored as the log's attachment: the configuration in force).
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }

    /// The scenario in force, with the quantities it sets.
    pub fn scenario(&self) -> Scenario {
        Scenario::named(self.scenario)
    }

    /// Gravity in the swing plane after the scenario's scaling, m/s².
    pub fn effective_gravity_mps2(&self) -> f64 {
        self.robot.gravity_mps2 * self.scenario().gravity_scale
    }

    pub fn period_s(&self) -> f64 {
        self.cycle.period_ns as f64 * 1e-9
    }

    /// Number of control cycles in `duration_s`.
    pub fn cycle_count(&self) -> u64 {
        (self.cycle.duration_s * 1e9 / self.cycle.period_ns as f64).round() as u64
    }

    /// Motor-side encoder increments per link revolution (2^bits × gear ratio).
    pub fn counts_per_link_rev(&self) -> f64 {
        (1u64 << self.drive.encoder_bits) as f64 * self.drive.gear_ratio
    }

    /// Link angle of one encoder increment, rad (7.67e-6 rad for 13 bits × 100).
    pub fn encoder_resolution_rad(&self) -> f64 {
        std::f64::consts::TAU / self.counts_per_link_rev()
    }

    pub fn joint_count(&self) -> usize {
        self.legs.len() * JOINTS_PER_LEG
    }

    /// All joint names in bus order (leg by leg, hip first).
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.legs
            .iter()
            .flat_map(|l| l.joints.iter().map(String::as_str))
    }

    /// (leg index, index in leg) of a joint name.
    pub fn find_joint(&self, name: &str) -> Option<(usize, usize)> {
        self.legs
            .iter()
            .enumerate()
            .find_map(|(li, leg)| leg.joints.iter().position(|j| j == name).map(|ji| (li, ji)))
    }

    /// `--live [ADDR]` from the command line: the live view on, at `addr` if not empty (checked
    /// like `live.listen`).
    pub fn enable_live(&mut self, addr: &str) -> Result<(), ConfigError> {
        if !addr.is_empty() {
            self.live.listen = addr.to_string();
        }
        self.live.enabled = true;
        self.validate("command line (--live)")
    }

    /// `--prefix` from the command line, checked by the rule of `bus.service_prefix`.
    pub fn override_service_prefix(&mut self, prefix: &str) -> Result<(), ConfigError> {
        validate::check_service_prefix("command line", "--prefix", prefix)?;
        self.bus.service_prefix = prefix.to_string();
        Ok(())
    }

    /// Apply a scenario chosen on the command line.
    pub fn with_scenario(mut self, scenario: ScenarioName) -> Config {
        self.scenario = scenario;
        self
    }
}

#[cfg(test)]
mod tests;
