//! `rtmaster inspect DIR` on a log root (a folder of session folders, e.g. `runs/`): one line
//! per session rather than an error, so a user can find the run to inspect.
//!
//! Each session is read to its end (the linear reader, no decoding): the duration needs the last
//! cycle's stamp, and whether it is complete needs each file's footer.
//!
//! `--json` keys: `sessions[] {session, path, start_wall_ns, start_utc, controller, duration_s,
//! complete, files, messages}`, `skipped[] {path, reason}` (folders that hold no log).

use super::read::{self, Item};
use rtmaster_shared::cdr::schema::topic;
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SessionLine {
    pub session: String,
    pub path: String,
    pub start_wall_ns: u64,
    pub start_utc: String,
    pub controller: String,
    /// From the first to the last logged control-state cycle, plus one period (as `inspect`).
    pub duration_s: f64,
    pub complete: bool,
    pub files: usize,
    pub messages: u64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Skipped {
    pub path: String,
    pub reason: String,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Sessions {
    pub sessions: Vec<SessionLine>,
    pub skipped: Vec<Skipped>,
}

/// A folder with sub-folders and no log files of its own: a log root (its sub-folders are
/// listed, those without a log named as such).
pub fn is_log_root(path: &Path) -> bool {
    path.is_dir()
        && read::log_files(path).is_err()
        && std::fs::read_dir(path)
            .is_ok_and(|entries| entries.filter_map(Result::ok).any(|e| e.path().is_dir()))
}

/// `YYYY-MM-DD HH:MM:SS` UTC of a wall-clock stamp.
pub fn utc(wall_ns: u64) -> String {
    let (year, month, day, rem) = crate::logger::utc_civil(wall_ns);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

fn session(dir: &Path) -> Result<SessionLine, String> {
    let files = read::log_files(dir)?;
    let mut metadata = None;
    let mut stamps: Option<(u64, u64)> = None;
    let (mut complete, mut messages) = (true, 0);
    for file in &files {
        let mut controller_channels: HashMap<u16, ()> = HashMap::new();
        let report = read::read_file(file, |item| match item {
            Item::Channel { id, topic: t, .. } if t == topic::CONTROLLER_STATE => {
                controller_channels.insert(id, ());
            }
            Item::Metadata { name, metadata: m } if name == "rtmaster" && metadata.is_none() => {
                metadata = Some(m);
            }
            Item::Message { header, .. }
                if controller_channels.contains_key(&header.channel_id) =>
            {
                let t = header.log_time;
                stamps = Some(stamps.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
            }
            _ => {}
        })?;
        complete &= report.complete;
        messages += report.messages;
    }
    let metadata = metadata.unwrap_or_default();
    let get = |k: &str| metadata.get(k).cloned().unwrap_or_default();
    let start_wall_ns = get("start_wall_ns").parse().unwrap_or(0);
    let period_ns: u64 = get("period_ns").parse().unwrap_or(0);
    let name = dir
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    Ok(SessionLine {
        session: if get("session").is_empty() {
            name
        } else {
            get("session")
        },
        path: dir.display().to_string(),
        start_wall_ns,
        start_utc: if start_wall_ns > 0 {
            utc(start_wall_ns)
        } else {
            "?".into()
        },
        controller: if get("controller").is_empty() {
            "?".into()
        } else {
            get("controller")
        },
        duration_s: stamps.map_or(0.0, |(a, b)| (b - a + period_ns) as f64 / 1e9),
        complete,
        files: files.len(),
        messages,
    })
}

/// Every session folder directly under `root`, oldest first.
pub fn list(root: &Path) -> Result<Sessions, String> {
    let mut dirs: Vec<_> = std::fs::read_dir(root)
        .map_err(|e| format!("{}: {e}", root.display()))?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    let mut out = Sessions {
        sessions: Vec::new(),
        skipped: Vec::new(),
    };
    for dir in dirs {
        match session(&dir) {
            Ok(s) => out.sessions.push(s),
            Err(reason) => out.skipped.push(Skipped {
                path: dir.display().to_string(),
                reason,
            }),
        }
    }
    out.sessions
        .sort_by(|a, b| (a.start_wall_ns, &a.session).cmp(&(b.start_wall_ns, &b.session)));
    Ok(out)
}

/// The listing as text, every line within 80 columns for the usual session names.
pub fn render(root: &Path, s: &Sessions) -> String {
    let mut out = format!(
        "{}: a log root, sessions: {}\n",
        root.display(),
        s.sessions.len(),
    );
    let width = s
        .sessions
        .iter()
        .map(|l| l.session.len())
        .max()
        .unwrap_or(7)
        .max(7);
    out.push_str(&format!(
        "{:<width$}  {:<19}  {:<10} {:>9}  state\n",
        "session", "start (UTC)", "controller", "duration"
    ));
    for l in &s.sessions {
        out.push_str(&format!(
            "{:<width$}  {:<19}  {:<10} {:>7.1} s  {}\n",
            l.session,
            l.start_utc,
            l.controller,
            l.duration_s,
            if l.complete { "complete" } else { "INCOMPLETE" }
        ));
    }
    if !s.sessions.is_empty() {
        out.push_str("one session in detail: rtmaster inspect <its folder>\n");
    }
    if !s.skipped.is_empty() {
        out.push_str(&format!(
            "not sessions: {} folders without a <session>_<N>.mcap file, e.g.\n  {}\n",
            s.skipped.len(),
            s.skipped[0].path
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates() {
        assert_eq!(utc(0), "1970-01-01 00:00:00");
        // 2000-02-29 12:34:56 UTC (a leap day) and 2026-12-15 21:33:11 UTC.
        assert_eq!(utc(951_827_696_000_000_000), "2000-02-29 12:34:56");
        assert_eq!(utc(1_797_370_391_000_000_000), "2026-12-15 21:33:11");
    }
}
