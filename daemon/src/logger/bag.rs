//! The rosbag2 `metadata.yaml` of a finished session folder, so that `ros2 bag info DIR`,
//! `ros2 bag play DIR` and `rosbags`' `AnyReader` open the folder as one bag.
//!
//! Written by the logger after the last file is finished and fsynced, from counts it kept while
//! writing (no file is read back). A session whose logging failed keeps no `metadata.yaml`: its
//! last file is footer-less and a bag reader would reject it. Format: rosbag2 metadata version 5
//! (storage `mcap`, per-file entries), the newest version every ROS 2 release since Humble reads;
//! QoS profiles are the empty string, as in the files' `offered_qos_profiles` channel metadata.

use super::files;
use rtmaster_shared::topics::{self, TOPICS};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The file's name in the session folder (rosbag2's).
pub const METADATA_FILE: &str = "metadata.yaml";
/// rosbag2 metadata version written.
pub const VERSION: u32 = 5;

/// What one finished MCAP file holds: messages per logged topic (in [`TOPICS`] order)
/// and the span of their log times.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileCounts {
    pub per_topic: [u64; topics::COUNT],
    pub first_ns: u64,
    pub last_ns: u64,
}

impl Default for FileCounts {
    fn default() -> Self {
        FileCounts {
            per_topic: [0; topics::COUNT],
            first_ns: u64::MAX,
            last_ns: 0,
        }
    }
}

impl FileCounts {
    pub fn count(&mut self, topic_index: usize, stamp_ns: u64) {
        self.per_topic[topic_index] += 1;
        self.first_ns = self.first_ns.min(stamp_ns);
        self.last_ns = self.last_ns.max(stamp_ns);
    }
    pub fn messages(&self) -> u64 {
        self.per_topic.iter().sum()
    }
    /// (start, duration) in ns; (0, 0) for a file without messages.
    fn span(&self) -> (u64, u64) {
        if self.messages() == 0 {
            (0, 0)
        } else {
            (self.first_ns, self.last_ns - self.first_ns)
        }
    }
}

/// The YAML text for the session's files, in order (`names[i]` is file i's name in the folder).
pub fn metadata_yaml(names: &[String], files: &[FileCounts]) -> String {
    let mut total = FileCounts::default();
    for f in files {
        for (t, n) in total.per_topic.iter_mut().zip(f.per_topic) {
            *t += n;
        }
        if f.messages() > 0 {
            total.first_ns = total.first_ns.min(f.first_ns);
            total.last_ns = total.last_ns.max(f.last_ns);
        }
    }
    let (start, duration) = total.span();
    let mut y = String::new();
    // `writeln!` into a String cannot fail.
    let _ = writeln!(y, "rosbag2_bagfile_information:");
    let _ = writeln!(y, "  version: {VERSION}");
    let _ = writeln!(y, "  storage_identifier: mcap");
    let _ = writeln!(y, "  duration:\n    nanoseconds: {duration}");
    let _ = writeln!(y, "  starting_time:\n    nanoseconds_since_epoch: {start}");
    let _ = writeln!(y, "  message_count: {}", total.messages());
    let _ = writeln!(y, "  topics_with_message_count:");
    for (t, n) in TOPICS.iter().zip(total.per_topic) {
        let _ = writeln!(y, "    - topic_metadata:");
        let _ = writeln!(y, "        name: {}", t.name);
        let _ = writeln!(y, "        type: {}", t.schema_name());
        let _ = writeln!(y, "        serialization_format: {}", t.message_encoding);
        let _ = writeln!(y, "        offered_qos_profiles: \"\"");
        let _ = writeln!(y, "      message_count: {n}");
    }
    let _ = writeln!(y, "  compression_format: \"\"");
    let _ = writeln!(y, "  compression_mode: \"\"");
    let _ = writeln!(y, "  relative_file_paths:");
    for name in names {
        let _ = writeln!(y, "    - {name}");
    }
    let _ = writeln!(y, "  files:");
    for (name, f) in names.iter().zip(files) {
        let (start, duration) = f.span();
        let _ = writeln!(y, "    - path: {name}");
        let _ = writeln!(
            y,
            "      starting_time:\n        nanoseconds_since_epoch: {start}"
        );
        let _ = writeln!(y, "      duration:\n        nanoseconds: {duration}");
        let _ = writeln!(y, "      message_count: {}", f.messages());
    }
    y
}

/// Writes `<session_dir>/metadata.yaml` (0600) through a temporary that is renamed into place
/// once fsynced, so a reader never sees half a file.
pub fn write_metadata(
    session_dir: &Path,
    paths: &[PathBuf],
    files: &[FileCounts],
) -> Result<(), String> {
    let names: Vec<String> = paths
        .iter()
        .map(|p| {
            p.file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
        })
        .collect();
    let text = metadata_yaml(&names, files);
    let target = session_dir.join(METADATA_FILE);
    let tmp = session_dir.join(format!(".{METADATA_FILE}.writing"));
    let e = |what: &str, x: std::io::Error| format!("{}: {what}: {x}", tmp.display());
    let mut f = files::create_replacing_stale(&tmp, files::FILE_MODE)?;
    f.write_all(text.as_bytes()).map_err(|x| e("write", x))?;
    f.sync_all().map_err(|x| e("fsync", x))?;
    std::fs::rename(&tmp, &target).map_err(|x| e("rename", x))?;
    files::fsync_dir(session_dir).map_err(|x| format!("{}: fsync: {x}", session_dir.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn totals_and_spans_add_up_over_the_files() {
        let mut a = FileCounts::default();
        a.count(0, 100);
        a.count(1, 100);
        a.count(4, 90);
        let mut b = FileCounts::default();
        b.count(0, 200);
        let y = metadata_yaml(&["s_0.mcap".into(), "s_1.mcap".into()], &[a, b]);
        assert!(y.contains("  message_count: 4\n"), "{y}");
        assert!(y.contains("nanoseconds_since_epoch: 90\n"), "{y}");
        assert!(y.contains("  duration:\n    nanoseconds: 110\n"), "{y}");
        assert!(
            y.contains("        name: /joint_states\n        type: sensor_msgs/msg/JointState\n")
        );
        assert!(
            y.contains("      message_count: 2\n"),
            "joint_states over both files: {y}"
        );
        assert!(y.contains("    - path: s_1.mcap\n"));
        let empty = metadata_yaml(&["e_0.mcap".into()], &[FileCounts::default()]);
        assert!(empty.contains("nanoseconds_since_epoch: 0\n"), "{empty}");
    }
}
