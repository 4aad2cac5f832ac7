//! Issue 13, parts 2 and 3 seen from the command line: `recover` never destroys its input, logs
//! are private whatever the umask, salvage follows no symlink and keeps mode and owner, a
//! salvage stopped at its memory limit leaves nothing behind, a chunk that inflates to 1 GiB
//! costs only its declared size, and a start refused on a full disk leaves no empty folder.
//! The owner and full-disk tests need root (chown, mount) and fail rather than pretend without.

use rtmaster_system_tests::*;
use std::io::{Read, Write};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

struct Outcome {
    code: Option<i32>,
    signal: Option<i32>,
    stdout: String,
    stderr: String,
    max_rss_kib: u64,
}

/// Runs `rtmaster args` under `umask`, reaping it with wait4 for its peak RSS (an upper bound:
/// Linux counts the forked test process's resident pages before the exec too).
// Reaped by wait4 below (std's wait() gives no rusage).
#[allow(clippy::zombie_processes)]
fn run(args: &[&std::ffi::OsStr], umask: u32) -> Outcome {
    let mut cmd = Command::new(rtmaster_bin());
    cmd.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    // SAFETY: umask is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            libc::umask(umask as libc::mode_t);
            Ok(())
        });
    }
    let mut child = cmd.spawn().expect("start rtmaster");
    let mut stdout = String::new();
    let mut stderr = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut stdout)
        .unwrap();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    let mut status = 0;
    // SAFETY: an all-zero rusage is valid; wait4 fills it for our own child.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let pid = child.id() as libc::pid_t;
    // SAFETY: waits for our own child and writes two values we own.
    assert_eq!(unsafe { libc::wait4(pid, &mut status, 0, &mut usage) }, pid);
    Outcome {
        code: libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status)),
        signal: libc::WIFSIGNALED(status).then(|| libc::WTERMSIG(status)),
        stdout,
        stderr,
        max_rss_kib: usage.ru_maxrss as u64,
    }
}

fn os(s: &str) -> &std::ffi::OsStr {
    std::ffi::OsStr::new(s)
}

fn mode(p: &Path) -> u32 {
    std::fs::symlink_metadata(p).unwrap().mode() & 0o7777
}

/// A finished log of 3000 cycles: `<dir>/s/s_0.mcap`.
fn finished_log(dir: &Path) -> PathBuf {
    let o = run(
        &[
            os("log-selftest"),
            os("--cycles"),
            os("3000"),
            os("--rate-hz"),
            os("0"),
            os("--session"),
            os("s"),
            os("--dir"),
            dir.as_os_str(),
        ],
        0o022,
    );
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    dir.join("s").join("s_0.mcap")
}

/// Half the log's bytes: a crash in the middle of the run.
fn half(log: &Path) -> usize {
    std::fs::metadata(log).unwrap().len() as usize / 2
}

/// What a crash leaves: the first `bytes` of a log, named like a session file of ours.
fn crashed_copy(log: &Path, dir: &Path, session: &str, bytes: usize) -> PathBuf {
    let d = dir.join(session);
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join(format!("{session}_0.mcap"));
    std::fs::write(&p, &std::fs::read(log).unwrap()[..bytes]).unwrap();
    p
}

#[test]
fn recover_refuses_every_output_that_is_its_input() {
    let dir = temp_dir("files_recover");
    let log = finished_log(&dir);
    let original = std::fs::read(&log).unwrap();
    let link = dir.join("link.mcap");
    std::os::unix::fs::symlink(&log, &link).unwrap();
    let hard = dir.join("hard.mcap");
    std::fs::hard_link(&log, &hard).unwrap();
    let session = dir.join("s");
    let cases: [(&Path, &Path); 5] = [
        (&log, &log),
        (&log, &link),
        (&log, &hard),
        (&session, &log),
        (&session, &session.join("s_7.mcap")),
    ];
    for (input, output) in cases {
        let o = run(
            &[os("recover"), input.as_os_str(), output.as_os_str()],
            0o022,
        );
        assert_eq!(
            o.code,
            Some(1),
            "{} -> {}",
            input.display(),
            output.display()
        );
        assert!(o.stderr.contains("refused"), "{}", o.stderr);
        assert_eq!(
            std::fs::read(&log).unwrap(),
            original,
            "the input is intact"
        );
    }
    assert!(!session.join("s_7.mcap").exists());
    let entries: Vec<_> = std::fs::read_dir(&session)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name() != "metadata.yaml")
        .collect();
    assert_eq!(entries.len(), 1, "nothing left beside the log: {entries:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn recover_writes_a_private_file_through_a_temporary_and_reports_losses() {
    let dir = temp_dir("files_recover_mode");
    let log = finished_log(&dir);
    let out = dir.join("out.mcap");
    let o = run(&[os("recover"), log.as_os_str(), out.as_os_str()], 0o000);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    assert_eq!(mode(&out), 0o600, "umask 000 does not widen it");
    assert!(
        o.stdout.contains("every message of the input was copied"),
        "{}",
        o.stdout
    );
    assert!(!dir.join("out.mcap.recovering").exists());
    // A zeroed page in the middle: the output says what is missing.
    let mut bytes = std::fs::read(&log).unwrap();
    bytes[600_000..604_096].fill(0);
    let torn = dir.join("torn.mcap");
    std::fs::write(&torn, &bytes).unwrap();
    let o = run(&[os("recover"), torn.as_os_str(), out.as_os_str()], 0o022);
    // Data was lost: not 0. The copy is finished all the same (5: done, but not all of it).
    assert_eq!(o.code, Some(5), "{}", o.stderr);
    assert!(o.stderr.contains("the input was damaged"), "{}", o.stderr);
    assert!(o.stdout.contains("skipped"), "{}", o.stdout);
    assert!(o.stdout.contains("cycles "), "{}", o.stdout);
    assert!(!o.stdout.contains("every message"), "{}", o.stdout);
    assert!(inspect_json(&out).is_ok_and(|j| j["complete"] == true));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Messages per topic of a log, from `inspect --json`.
fn per_topic(path: &Path) -> serde_json::Map<String, serde_json::Value> {
    let j = inspect_json(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    j["messages_per_topic"]
        .as_object()
        .cloned()
        .unwrap_or_default()
}

/// The first page holds the header, every schema and channel definition and the metadata: zeroed
/// (a torn write), the messages after it lost their topics. Now a finished file's definitions
/// come from its summary, and a crashed file's from rtmaster's own channel table, each accepted
/// only if the channel's messages decode as that type; only what the page itself held is lost.
#[test]
fn a_zeroed_first_page_costs_no_channel() {
    let dir = temp_dir("files_first_page");
    let log = finished_log(&dir);
    let whole = per_topic(&log);
    let len = std::fs::metadata(&log).unwrap().len() as usize;
    let crashed = crashed_copy(&log, &dir, "c", len * 2 / 3);
    for (name, src) in [("finished", &log), ("crashed", &crashed)] {
        let mut bytes = std::fs::read(src).unwrap();
        bytes[..4096].fill(0);
        let torn = dir.join(format!("{name}_torn.mcap"));
        std::fs::write(&torn, &bytes).unwrap();
        let out = dir.join(format!("{name}_out.mcap"));
        let o = run(&[os("recover"), torn.as_os_str(), out.as_os_str()], 0o022);
        assert_eq!(
            o.code,
            Some(5),
            "{name}: the page is lost: {}{}",
            o.stdout,
            o.stderr
        );
        assert!(
            !o.stdout.contains("not copied"),
            "{name}: every message read was copied: {}",
            o.stdout
        );
        let how = if name == "finished" {
            "from its copy in the file's summary"
        } else {
            "from rtmaster's own channel table"
        };
        assert!(
            o.stdout
                .contains("/joint_states): its definition was lost; rebuilt")
                && o.stdout.contains(how),
            "{name}: {}",
            o.stdout
        );
        let got = per_topic(&out);
        let reference = if name == "finished" {
            whole.clone()
        } else {
            let plain = dir.join("crashed_plain.mcap");
            let o = run(
                &[os("recover"), crashed.as_os_str(), plain.as_os_str()],
                0o022,
            );
            assert!(o.code == Some(0) || o.code == Some(5), "{}", o.stderr);
            per_topic(&plain)
        };
        for topic in [
            "/joint_states",
            "/rtmaster/controller_state",
            "/rtmaster/cycle_timing",
        ] {
            let n = got.get(topic).and_then(|v| v.as_u64()).unwrap_or(0);
            let want = reference[topic].as_u64().unwrap();
            eprintln!("MEASURED first page zeroed ({name}): {topic} {n} of {want} messages");
            // The page held the definitions and the metadata, at most a few messages.
            assert!(
                n > 0 && n + 50 >= want && n <= want,
                "{name}: {topic}: {n} of {want} messages copied: {}",
                o.stdout
            );
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn logs_and_session_folders_are_private_whatever_the_umask() {
    let dir = temp_dir("files_umask");
    let logs = dir.join("logs");
    let o = run(
        &[
            os("log-selftest"),
            os("--cycles"),
            os("200"),
            os("--rate-hz"),
            os("0"),
            os("--session"),
            os("u"),
            os("--dir"),
            logs.as_os_str(),
        ],
        0o000,
    );
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    assert_eq!(mode(&logs), 0o700);
    assert_eq!(mode(&logs.join("u")), 0o700);
    assert_eq!(mode(&logs.join("u").join("u_0.mcap")), 0o600);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn salvage_follows_no_symlink_and_keeps_mode_and_owner() {
    assert_eq!(
        unsafe { libc::geteuid() },
        0,
        "chown to another owner needs root (this test cannot run unprivileged)"
    );
    let dir = temp_dir("files_salvage");
    let log = finished_log(&dir.join("src"));
    let logs = dir.join("logs");
    let crashed = crashed_copy(&log, &logs, "c", half(&log));
    std::fs::set_permissions(&crashed, std::fs::Permissions::from_mode(0o640)).unwrap();
    std::os::unix::fs::chown(&crashed, Some(4321), Some(4322)).unwrap();
    // A symlink named like a session file, pointing at another crashed log (root-only).
    let secret = crashed_copy(&log, &dir.join("secret"), "x", half(&log));
    std::fs::set_permissions(&secret, std::fs::Permissions::from_mode(0o600)).unwrap();
    let secret_bytes = std::fs::read(&secret).unwrap();
    let planted = logs.join("c").join("c_1.mcap");
    std::os::unix::fs::symlink(&secret, &planted).unwrap();

    let o = run(&[os("salvage"), logs.as_os_str()], 0o000);
    assert_eq!(o.code, Some(1), "the refusal is an error: {}", o.stderr);
    assert!(
        o.stderr.contains("c_1.mcap: refused: a symbolic link"),
        "{}",
        o.stderr
    );
    assert!(
        o.stderr.contains("finished the crashed log"),
        "{}",
        o.stderr
    );
    assert_eq!(
        std::fs::read(&secret).unwrap(),
        secret_bytes,
        "not followed"
    );
    assert!(
        std::fs::symlink_metadata(&planted)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    for p in [crashed.clone(), crashed.with_extension("mcap.crashed")] {
        let m = std::fs::metadata(&p).unwrap();
        assert_eq!(m.mode() & 0o7777, 0o640, "{}", p.display());
        assert_eq!((m.uid(), m.gid()), (4321, 4322), "{}", p.display());
    }
    assert!(inspect_json(&crashed).unwrap()["complete"] == true);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn salvage_stopped_at_its_memory_limit_leaves_the_log_as_it_was_and_no_temporary() {
    let dir = temp_dir("files_salvage_limit");
    let log = finished_log(&dir.join("src"));
    let logs = dir.join("logs");
    let crashed = crashed_copy(&log, &logs, "c", half(&log));
    let before = std::fs::read(&crashed).unwrap();
    // 16 MiB of address space: the worker cannot even map its buffers and dies.
    let o = run(
        &[
            os("salvage"),
            logs.as_os_str(),
            os("--memory-limit-mb"),
            os("16"),
        ],
        0o022,
    );
    assert_eq!(o.code, Some(1), "{}", o.stderr);
    assert!(o.stderr.contains("salvage worker died"), "{}", o.stderr);
    assert_eq!(std::fs::read(&crashed).unwrap(), before);
    let left: Vec<_> = std::fs::read_dir(logs.join("c"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("c_0.mcap")]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Magic, a Header record saying `rtmaster`, and one chunk declaring `declared` bytes whose zstd
/// data inflates to 1 GiB of zeros; no footer (a crashed file, so salvage takes it too).
fn inflation_bomb(path: &Path, declared: u64, data: &[u8]) {
    let mut f = b"\x89MCAP0\r\n".to_vec();
    let string = |b: &mut Vec<u8>, s: &str| {
        b.extend_from_slice(&(s.len() as u32).to_le_bytes());
        b.extend_from_slice(s.as_bytes());
    };
    let mut header = Vec::new();
    string(&mut header, "ros2");
    string(&mut header, "rtmaster bomb");
    f.push(0x01);
    f.extend_from_slice(&(header.len() as u64).to_le_bytes());
    f.extend_from_slice(&header);
    let mut chunk = Vec::new();
    chunk.extend_from_slice(&0u64.to_le_bytes());
    chunk.extend_from_slice(&0u64.to_le_bytes());
    chunk.extend_from_slice(&declared.to_le_bytes());
    chunk.extend_from_slice(&0u32.to_le_bytes());
    string(&mut chunk, "zstd");
    chunk.extend_from_slice(&(data.len() as u64).to_le_bytes());
    chunk.extend_from_slice(data);
    f.push(0x06);
    f.extend_from_slice(&(chunk.len() as u64).to_le_bytes());
    f.extend_from_slice(&chunk);
    std::fs::write(path, f).unwrap();
}

#[test]
fn a_chunk_inflating_to_1_gib_costs_only_its_declared_size() {
    let dir = temp_dir("files_bomb");
    let session = dir.join("logs").join("b");
    std::fs::create_dir_all(&session).unwrap();
    let bomb = session.join("b_0.mcap");
    let out = dir.join("out.mcap");
    let mut z = zstd::stream::write::Encoder::new(Vec::new(), 1).unwrap();
    let zeros = vec![0u8; 1 << 20];
    for _ in 0..1024 {
        z.write_all(&zeros).unwrap();
    }
    let data = z.finish().unwrap();
    drop(zeros);
    for declared in [1u64 << 20, 1 << 30] {
        inflation_bomb(&bomb, declared, &data);
        assert!(
            std::fs::metadata(&bomb).unwrap().len() < 1 << 20,
            "a small file"
        );
        let logs = dir.join("logs");
        for args in [
            vec![os("inspect"), bomb.as_os_str(), os("--json")],
            vec![os("recover"), bomb.as_os_str(), out.as_os_str()],
            vec![os("salvage"), logs.as_os_str(), os("--worker")],
        ] {
            let o = run(&args, 0o022);
            eprintln!(
                "{:?} declared {declared}: exit {:?}, max RSS {} KiB",
                args[0], o.code, o.max_rss_kib
            );
            assert_eq!(o.signal, None, "{:?}: {}", args, o.stderr);
            assert!(
                o.max_rss_kib < 200 << 10,
                "{args:?} declared {declared}: {} KiB",
                o.max_rss_kib
            );
        }
        let _ = std::fs::remove_file(session.join("b_0.mcap.crashed"));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_start_refused_on_a_full_disk_leaves_no_session_folder() {
    let dir = temp_dir("files_full");
    let st = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=4k", "tmpfs"])
        .arg(&dir)
        .status()
        .expect("run mount");
    assert!(
        st.success(),
        "mount -t tmpfs needs root (this test cannot run unprivileged)"
    );
    let o = run(
        &[
            os("log-selftest"),
            os("--cycles"),
            os("10"),
            os("--session"),
            os("full"),
            os("--dir"),
            dir.as_os_str(),
        ],
        0o022,
    );
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    let _ = Command::new("umount").arg(&dir).status();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(o.code, Some(1), "{}", o.stderr);
    assert!(
        o.stderr.contains("No space left on device"),
        "the cause is named: {}",
        o.stderr
    );
    assert!(left.is_empty(), "left behind: {left:?}");
}
