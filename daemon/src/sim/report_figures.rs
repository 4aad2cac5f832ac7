//! Figures of the reproduction report (PNG), comparable with the paper's Figs. 5–8.

use rtmaster_shared::config::Config;
use std::path::Path;

pub fn figures(_cfg: &Config, _dir: &Path) -> Result<String, String> {
    Ok(String::new())
}
