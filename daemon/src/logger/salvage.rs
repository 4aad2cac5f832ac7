//! Finishing the logs of a crashed run at the next start, so that every file of the log folder
//! opens in the indexed readers (Foxglove, rosbag2, Python `make_reader`) without anyone having
//! to remember `rtmaster recover`.
//!
//! A live writer holds an exclusive `flock` on its open file ([`lock_exclusive`]); the kernel
//! drops it when the process dies, however it dies. So a file without footer whose lock can be
//! taken belongs to nobody: it was cut by a crash. Its finished copy takes its place and the
//! original is kept beside it as `<name>.mcap.crashed` (readers of a session folder skip it).

use crate::inspect::recover::recover;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// The 8 bytes that open and close every MCAP file.
const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Takes an exclusive lock on `file` without waiting; `false` if another open file holds it.
pub fn lock_exclusive(file: &File) -> bool {
    // SAFETY: flock on a descriptor we own; it only changes the lock state.
    unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) == 0 }
}

/// One crashed file, finished.
#[derive(Debug, Clone, PartialEq)]
pub struct Salvaged {
    /// The finished copy, under the original name.
    pub path: PathBuf,
    /// The original, renamed.
    pub crashed: PathBuf,
    pub messages: u64,
}

/// Finished (ends with the magic) or too short to hold anything (a writer locks its file before
/// it writes the first byte, so a live file this short may just be unlocked yet).
fn finished_or_empty(file: &mut File) -> std::io::Result<bool> {
    let len = file.metadata()?.len();
    if len < 2 * MCAP_MAGIC.len() as u64 {
        return Ok(true);
    }
    file.seek(SeekFrom::End(-(MCAP_MAGIC.len() as i64)))?;
    let mut tail = [0u8; 8];
    file.read_exact(&mut tail)?;
    Ok(&tail == MCAP_MAGIC)
}

/// Every `<log_dir>/<session>/*.mcap`, sorted. Listed before this process starts its own log,
/// so its own new file is never among them.
pub fn candidates(log_dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(sessions) = std::fs::read_dir(log_dir) else {
        return out;
    };
    for session in sessions.flatten().map(|e| e.path()).filter(|p| p.is_dir()) {
        let Ok(files) = std::fs::read_dir(&session) else {
            continue;
        };
        out.extend(
            files
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "mcap")),
        );
    }
    out.sort();
    out
}

/// Finishes one file if it is footer-less and unowned; `Ok(None)` if it is finished or live.
pub fn salvage_file(path: &Path) -> Result<Option<Salvaged>, String> {
    let e = |what: &str, err: &dyn std::fmt::Display| format!("{}: {what}: {err}", path.display());
    let mut file = File::open(path).map_err(|x| e("open", &x))?;
    if finished_or_empty(&mut file).map_err(|x| e("read", &x))? || !lock_exclusive(&file) {
        return Ok(None);
    }
    // Held until the copy has replaced the original: a second salvager skips the file.
    let mut name = path.as_os_str().to_owned();
    name.push(".recovering");
    let tmp = PathBuf::from(name);
    let recovered = match recover(path, &tmp) {
        Ok(r) => r,
        Err(err) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(err);
        }
    };
    let mut name = path.as_os_str().to_owned();
    name.push(".crashed");
    let crashed = PathBuf::from(name);
    std::fs::rename(path, &crashed).map_err(|x| e("rename to .crashed", &x))?;
    std::fs::rename(&tmp, path).map_err(|x| e("put the finished copy in place", &x))?;
    drop(file);
    Ok(Some(Salvaged {
        path: path.to_path_buf(),
        crashed,
        messages: recovered.messages,
    }))
}

/// Finishes every crashed file among `files`; one result per file acted on.
pub fn salvage_files(files: &[PathBuf]) -> Vec<Result<Salvaged, String>> {
    files
        .iter()
        .filter_map(|p| salvage_file(p).transpose())
        .collect()
}

/// The start-up line for one result.
pub fn describe(result: &Result<Salvaged, String>) -> String {
    match result {
        Ok(s) => format!(
            "rtmaster: finished the crashed log {} ({} messages); the original is kept as {}",
            s.path.display(),
            s.messages,
            s.crashed.display()
        ),
        Err(e) => format!("rtmaster: warning: could not finish a crashed log: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::logger::{self, RunInfo, selftest::synthetic_record};
    use rtmaster_shared::config::Config;

    #[test]
    fn a_live_file_and_a_finished_one_are_left_alone_an_unowned_torn_one_is_finished() {
        let dir = std::env::temp_dir().join(format!("rtm-salvage-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut cfg = Config::default_config();
        cfg.log.flush_interval_ms = 10;
        let info = RunInfo::from_config(&cfg, "s", "lockstep", "test");
        let (producer, handle) = logger::start(&cfg, &dir, info).unwrap();
        for k in 0..3000 {
            assert!(producer.push_cycle_waiting(&synthetic_record(k, 1_000_000, 6)));
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
        let live = dir.join("s").join("s_0.mcap");
        // A copy of the live file is what a crash leaves: torn, footer-less, and nobody holds it.
        let torn = dir.join("s").join("s_1.mcap");
        std::fs::copy(&live, &torn).unwrap();
        assert_eq!(candidates(&dir), vec![live.clone(), torn.clone()]);
        assert_eq!(
            salvage_file(&live).unwrap(),
            None,
            "the writer holds its file"
        );
        let s = salvage_file(&torn)
            .unwrap()
            .expect("the torn copy is finished");
        assert!(s.messages > 0);
        assert!(s.crashed.ends_with("s_1.mcap.crashed") && s.crashed.exists());
        assert_eq!(salvage_file(&torn).unwrap(), None, "now finished");
        handle.finish().unwrap();
        assert_eq!(salvage_file(&live).unwrap(), None, "finished by its writer");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
