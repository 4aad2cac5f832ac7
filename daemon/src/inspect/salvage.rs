//! Finishing the logs of a crashed run at the next start, so that every file of the log folder
//! opens in the indexed readers (Foxglove, rosbag2, Python `make_reader`) without anyone having
//! to remember `rtmaster recover`.
//!
//! A live writer holds an exclusive `flock` on its open file ([`files::lock_for_writing`], taken before
//! its first byte); the kernel drops it when the process dies, however it dies. So a file of
//! ours without footer whose lock can be taken was cut by a crash. "Ours" is strict: named
//! `<session>/<session>_<N>.mcap` and written by the `rtmaster` library (MCAP header), so a
//! recording of another tool, or `recover`'s own output, is never touched. Its finished copy
//! atomically takes its place (`rename`) and the original stays beside it as a hard link,
//! `<name>.mcap.crashed`, which readers of a session folder skip. The copy is written to
//! `<name>.mcap.recovering` with the original's mode and owner; an interrupted salvage leaves the
//! original in place, and its `.recovering` file is removed by the supervising process (or the
//! next start). Files are opened with `O_NOFOLLOW`: a symlink or a file with a second hard link
//! named like ours is refused, never read through.
//!
//! The daemon runs this as a child process (`rtmaster salvage DIR`): its memory traffic
//! (chunk buffers mapped and unmapped) then cannot send TLB-shootdown interrupts to the RT core.
//! That process only supervises: the work runs in a second child (`--worker`) with an
//! address-space limit, killed at a time limit, because the log it reads may be damaged or
//! crafted (the reader bounds every allocation anyway: [`super::records`]).
//!
//! Here, with `recover`, and not in the logger: the logger only writes (and locks) files, so it
//! never imports the readers.

use super::records::Limits;
use super::recover::recover_into;
use crate::logger::files::{self, lock_exclusive};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::os::fd::AsRawFd;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// The 8 bytes that open and close every MCAP file.
const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// The `library` field of every file rtmaster writes starts with this.
const LIBRARY_PREFIX: &[u8] = b"rtmaster";

/// One crashed file, finished.
#[derive(Debug, Clone, PartialEq)]
pub struct Salvaged {
    /// The finished copy, under the original name.
    pub path: PathBuf,
    /// The original, kept.
    pub crashed: PathBuf,
    pub messages: u64,
}

fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(suffix);
    PathBuf::from(name)
}

/// `<dir>/<session>/<session>_<N>.mcap`.
fn named_like_ours(path: &Path) -> bool {
    let (Some(stem), Some(dir)) = (
        path.file_stem().and_then(|s| s.to_str()),
        path.parent()
            .and_then(|d| d.file_name())
            .and_then(|d| d.to_str()),
    ) else {
        return false;
    };
    path.extension().is_some_and(|x| x == "mcap")
        && stem
            .strip_prefix(dir)
            .and_then(|rest| rest.strip_prefix('_'))
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

/// Magic, then the Header record (opcode 1, u64 length, profile, library): library is ours.
fn written_by_rtmaster(file: &mut File) -> std::io::Result<bool> {
    let mut head = [0u8; 512];
    file.seek(SeekFrom::Start(0))?;
    let n = file.read(&mut head)?;
    let head = &head[..n];
    let u32_at = |i: usize| -> Option<usize> {
        Some(u32::from_le_bytes(head.get(i..i + 4)?.try_into().ok()?) as usize)
    };
    if head.len() < 17 || &head[..8] != MCAP_MAGIC || head[8] != 0x01 {
        return Ok(false);
    }
    let Some(profile_len) = u32_at(17) else {
        return Ok(false);
    };
    let lib_at = 21 + profile_len;
    let Some(lib_len) = u32_at(lib_at) else {
        return Ok(false);
    };
    Ok(head
        .get(lib_at + 4..lib_at + 4 + lib_len)
        .is_some_and(|lib| lib.starts_with(LIBRARY_PREFIX)))
}

/// Finished (ends with the magic) or too short to hold anything.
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

fn same_file(a: &std::fs::Metadata, b: &std::fs::Metadata) -> bool {
    a.dev() == b.dev() && a.ino() == b.ino()
}

/// Every `<log_dir>/<session>/<session>_<N>.mcap`, sorted; stale `.recovering` files of an
/// interrupted salvage (unlocked: nobody is writing them) are removed on the way. A session
/// folder that is a symlink is not entered; a file that is one is listed, for
/// [`salvage_file`] to refuse by name.
pub fn candidates(log_dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(sessions) = std::fs::read_dir(log_dir) else {
        return out;
    };
    for session in sessions
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .map(|e| e.path())
    {
        let Ok(files) = std::fs::read_dir(&session) else {
            continue;
        };
        for p in files.flatten().map(|e| e.path()) {
            if p.extension().is_some_and(|x| x == "recovering") {
                remove_if_stale(&p);
            } else if named_like_ours(&p) {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Removes a `.recovering` file nobody holds (its salvager died or was stopped).
fn remove_if_stale(p: &Path) {
    if files::open_regular_nofollow(p).is_ok_and(|f| lock_exclusive(&f)) {
        let _ = std::fs::remove_file(p);
    }
}

/// Every `.recovering` file under `<log_dir>/<session>/` nobody holds: what a salvage child
/// stopped at its memory or time limit left.
pub fn remove_stale_temporaries(log_dir: &Path) {
    candidates(log_dir);
}

/// Creates the finished copy's file with the original's mode and owner: a root-only 0600 log
/// stays root-only.
fn create_like(tmp: &Path, original: &std::fs::Metadata) -> Result<File, String> {
    let mode = original.mode() & 0o7777;
    let out = files::create_replacing_stale(tmp, mode)?;
    let give = || -> std::io::Result<()> {
        // SAFETY: geteuid/getegid read process credentials; fchown on a descriptor we own.
        let (uid, gid) = unsafe { (libc::geteuid(), libc::getegid()) };
        if (original.uid(), original.gid()) != (uid, gid)
            && unsafe { libc::fchown(out.as_raw_fd(), original.uid(), original.gid()) } != 0
        {
            return Err(std::io::Error::last_os_error());
        }
        // fchown may clear set-id bits; the mode is the original's again.
        out.set_permissions(std::fs::Permissions::from_mode(mode))
    };
    give().map_err(|x| {
        let _ = std::fs::remove_file(tmp);
        format!(
            "{}: cannot give the finished copy the original's owner {}:{} and mode {mode:o}: {x}",
            tmp.display(),
            original.uid(),
            original.gid()
        )
    })?;
    Ok(out)
}

/// Finishes one file if it is ours, footer-less and unowned; `Ok(None)` otherwise. A symlink, a
/// FIFO or a file with other hard links is refused (`Err`), never followed.
pub fn salvage_file(path: &Path) -> Result<Option<Salvaged>, String> {
    salvage_file_with(path, Limits::default())
}

pub fn salvage_file_with(path: &Path, limits: Limits) -> Result<Option<Salvaged>, String> {
    let e = |what: &str, err: &dyn std::fmt::Display| format!("{}: {what}: {err}", path.display());
    if !named_like_ours(path) {
        return Ok(None);
    }
    let mut file = files::open_regular_nofollow(path).map_err(|x| e("refused", &x))?;
    // Lock first, then look: a writer that finishes in between would otherwise hand us a
    // complete file; a salvager that swapped the file would hand us its old inode.
    if !lock_exclusive(&file) {
        return Ok(None);
    }
    let held = file.metadata().map_err(|x| e("stat", &x))?;
    let now = std::fs::symlink_metadata(path).map_err(|x| e("stat", &x))?;
    if !same_file(&held, &now)
        || finished_or_empty(&mut file).map_err(|x| e("read", &x))?
        || !written_by_rtmaster(&mut file).map_err(|x| e("read", &x))?
    {
        return Ok(None);
    }
    let crashed = with_suffix(path, ".crashed");
    // A link to this very file left by an interrupted salvage is the one other name allowed.
    let crashed_is_ours = match std::fs::symlink_metadata(&crashed) {
        Ok(m) if same_file(&m, &held) => true,
        Ok(_) => {
            return Err(format!(
                "{}: not finished in place: {} exists and is another file",
                path.display(),
                crashed.display()
            ));
        }
        Err(_) => false,
    };
    let names = 1 + u64::from(crashed_is_ours);
    if held.nlink() != names {
        return Err(format!(
            "{}: refused: the file has {} hard links, so another name shares it",
            path.display(),
            held.nlink()
        ));
    }
    if crashed_is_ours {
        std::fs::remove_file(&crashed).map_err(|x| e("remove old link", &x))?;
    }
    // Nobody can swap `path` while we hold its lock: the copy reads this very file.
    let tmp = with_suffix(path, ".recovering");
    let out = create_like(&tmp, &held)?;
    let finish = || -> Result<u64, String> {
        let source = file.try_clone().map_err(|x| e("dup", &x))?;
        let recovered = recover_into(&[(path.to_path_buf(), source)], out, limits, &tmp)?;
        std::fs::hard_link(path, &crashed).map_err(|x| e("keep the original", &x))?;
        std::fs::rename(&tmp, path).map_err(|x| e("put the finished copy in place", &x))?;
        let _ = files::fsync_dir(path.parent().unwrap_or(Path::new(".")));
        Ok(recovered.messages)
    };
    let messages = finish().inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })?;
    drop(file);
    Ok(Some(Salvaged {
        path: path.to_path_buf(),
        crashed,
        messages,
    }))
}

/// Finishes every crashed file among `files`; one result per file acted on.
pub fn salvage_files(files: &[PathBuf]) -> Vec<Result<Salvaged, String>> {
    salvage_files_with(files, Limits::default())
}

pub fn salvage_files_with(files: &[PathBuf], limits: Limits) -> Vec<Result<Salvaged, String>> {
    files
        .iter()
        .filter_map(|p| salvage_file_with(p, limits).transpose())
        .collect()
}

/// The line for one result.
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

/// `rtmaster salvage LOG_DIR`: what the daemon starts at its start, also usable by hand.
///
/// The work runs in a child (`--worker`) whose address space is capped (`RLIMIT_AS`) and which
/// is killed at the time limit; this process then removes any `.recovering` file the child left,
/// so a crafted or huge log costs at most the limits, never the machine or a stray file.
#[derive(Debug, clap::Args)]
pub struct SalvageArgs {
    /// The log folder (`log.dir`): every `<session>/<session>_N.mcap` under it is considered.
    pub log_dir: PathBuf,
    /// Address-space limit of the worker, MiB (0: none).
    #[arg(long, default_value_t = 1024)]
    pub memory_limit_mb: u64,
    /// The worker is killed after this many seconds (0: no limit).
    #[arg(long, default_value_t = 600)]
    pub time_limit_s: u64,
    /// Largest record or inflated chunk read, MiB (anything larger counts as damage).
    #[arg(long, default_value_t = crate::inspect::records::DEFAULT_MAX_RECORD_BYTES >> 20)]
    pub max_record_mb: u64,
    /// Do the work in this process (what the supervising process runs).
    #[arg(long, hide = true)]
    pub worker: bool,
}

fn worker(args: &SalvageArgs) -> Result<(), String> {
    if args.memory_limit_mb > 0 {
        let bytes = args.memory_limit_mb.saturating_mul(1 << 20);
        let lim = libc::rlimit {
            rlim_cur: bytes,
            rlim_max: bytes,
        };
        // SAFETY: setrlimit reads one struct we own.
        if unsafe { libc::setrlimit(libc::RLIMIT_AS, &lim) } != 0 {
            return Err(format!(
                "cannot set the memory limit: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    let limits = Limits {
        max_record_bytes: args.max_record_mb.saturating_mul(1 << 20),
    };
    let results = salvage_files_with(&candidates(&args.log_dir), limits);
    for r in &results {
        eprintln!("{}", describe(r));
    }
    if results.iter().any(Result::is_err) {
        // Each failure is on stderr already; the supervisor reports the status.
        std::process::exit(1);
    }
    Ok(())
}

fn supervise(args: &SalvageArgs) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| format!("no path to this program: {e}"))?;
    let mut child = std::process::Command::new(exe)
        .arg("salvage")
        .arg(&args.log_dir)
        .arg("--worker")
        .arg(format!("--memory-limit-mb={}", args.memory_limit_mb))
        .arg(format!("--max-record-mb={}", args.max_record_mb))
        .stdin(std::process::Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot start the salvage worker: {e}"))?;
    let deadline = (args.time_limit_s > 0)
        .then(|| std::time::Instant::now() + std::time::Duration::from_secs(args.time_limit_s));
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break Ok(status),
            Ok(None) if deadline.is_some_and(|d| std::time::Instant::now() >= d) => {
                let _ = child.kill();
                let _ = child.wait();
                break Err(format!(
                    "the salvage worker was stopped at its time limit of {} s",
                    args.time_limit_s
                ));
            }
            Ok(None) => std::thread::sleep(std::time::Duration::from_millis(20)),
            Err(e) => break Err(format!("waiting for the salvage worker: {e}")),
        }
    };
    remove_stale_temporaries(&args.log_dir);
    let status = status?;
    if status.success() {
        return Ok(());
    }
    use std::os::unix::process::ExitStatusExt;
    Err(match status.signal() {
        Some(sig) => format!(
            "the salvage worker died of signal {sig} (memory limit {} MiB?); the crashed logs \
             are left as they were",
            args.memory_limit_mb
        ),
        None => "some crashed logs could not be finished".into(),
    })
}

pub fn main(args: SalvageArgs) -> Result<(), String> {
    for w in rtmaster_shared::rt::apply(&rtmaster_shared::rt::RtRequest::housekeeping(0)).warnings {
        eprintln!("rtmaster salvage: warning: {w}");
    }
    if args.worker {
        worker(&args)
    } else {
        supervise(&args)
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
        let foreign_name = dir.join("s").join("copy.mcap");
        std::fs::copy(&live, &foreign_name).unwrap();
        std::fs::copy(&live, &torn).unwrap();
        assert_eq!(
            candidates(&dir),
            vec![live.clone(), torn.clone()],
            "not copy.mcap"
        );
        assert_eq!(
            salvage_file(&foreign_name).unwrap(),
            None,
            "not named like ours"
        );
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
