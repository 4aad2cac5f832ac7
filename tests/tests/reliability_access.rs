//! Issue 6, "let nobody in": the shared-memory resources are the owner's alone, another user can
//! neither ask nor join nor publish, and no network listener exists in the daemon or the emulators.

use rtmaster_shared::bus::shm_access::{iceoryx2_file_prefix, runtime_dir};
use rtmaster_system_tests::*;
use std::collections::HashSet;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn start(prefix: &str) -> (Watched, Vec<Watched>) {
    let d = Watched::spawn(
        "rtmaster",
        rtmaster().args(["run", "--duration", "30", "--prefix", prefix]),
    );
    let joints = joint_names();
    let emus: Vec<Watched> = joints
        .iter()
        .map(|j| spawn_emulator_watched(j, prefix, None))
        .collect();
    wait_all_enabled(prefix, &joints);
    (d, emus)
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            }
            out.push(p);
        }
    }
}

/// Every iceoryx2 file (shared memory, event sockets, service and node records) is owner-only,
/// iceoryx2's global management segment included: iceoryx2 creates it 0666, rtmaster runs under
/// its own iceoryx2 prefix and narrows it to 0600 (`shared::bus::shm_access`).
#[test]
fn shared_memory_and_sockets_are_owner_only() {
    let _serial = serial();
    let prefix = unique_prefix("rel_perm");
    let (_d, _emus) = start(&prefix);
    let uid = unsafe { libc::getuid() };
    let mut files = Vec::new();
    walk(
        &runtime_dir().expect("runtime folder").join("iceoryx2"),
        &mut files,
    );
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        if e.file_name()
            .to_string_lossy()
            .starts_with(&iceoryx2_file_prefix())
        {
            files.push(e.path());
        }
    }
    let mut open_files = Vec::new();
    let mut dirs = Vec::new();
    let mut checked = 0;
    for f in &files {
        let Ok(m) = std::fs::symlink_metadata(f) else {
            continue;
        };
        if m.uid() != uid {
            continue;
        }
        let mode = m.permissions().mode() & 0o777;
        if m.is_dir() {
            dirs.push(format!("{:o} {}", mode, f.display()));
            assert_eq!(mode & 0o007, 0, "world access to {}", f.display());
            continue;
        }
        checked += 1;
        if mode & 0o077 != 0 {
            open_files.push((f.clone(), mode));
        }
    }
    eprintln!(
        "MEASURED permissions: {checked} iceoryx2 files checked; not owner-only: {:?}; folders: {}",
        open_files
            .iter()
            .map(|(p, m)| format!("{m:o} {}", p.display()))
            .collect::<Vec<_>>(),
        dirs.iter().take(3).cloned().collect::<Vec<_>>().join(", ")
    );
    assert!(checked >= 10, "found the run's files");
    assert!(
        files
            .iter()
            .any(|f| f.to_string_lossy().ends_with(".global_mgmt")),
        "the management segment was among the files checked"
    );
    assert!(open_files.is_empty(), "not owner-only: {open_files:?}");
}

/// Another (unprivileged) user cannot ask the daemon, stop it, or join as a joint.
#[test]
fn another_user_cannot_ask_stop_or_join() {
    let _serial = serial();
    let prefix = unique_prefix("rel_user");
    let (_d, _emus) = start(&prefix);
    let as_nobody = |bin: PathBuf, args: &[&str]| {
        Command::new("setpriv")
            .args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
            .arg(bin)
            .args(args)
            .output()
            .expect("setpriv")
    };
    let st = as_nobody(rtmaster_bin(), &["status", "--prefix", &prefix]);
    assert!(
        !st.status.success(),
        "status as nobody: {}",
        String::from_utf8_lossy(&st.stdout)
    );
    let stop = as_nobody(rtmaster_bin(), &["stop", "--prefix", &prefix]);
    assert!(!stop.status.success());
    let mut emu = Command::new("setpriv")
        .args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
        .arg(emulator_bin())
        .args(["--joint", "r_hip_pitch", "--prefix", &prefix])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let joined = emu.try_wait().unwrap().is_none();
    let _ = emu.kill();
    let out = emu.wait_with_output().unwrap();
    let s = status_raw(&prefix).expect("still running for its owner");
    eprintln!(
        "MEASURED other user: status → {:?}; stop → {:?}; emulator → {}",
        String::from_utf8_lossy(&st.stderr).trim(),
        String::from_utf8_lossy(&stop.stderr).trim(),
        String::from_utf8_lossy(&out.stderr)
            .lines()
            .next()
            .unwrap_or("")
    );
    assert!(s.contains("phase=running"), "{s}");
    assert!(
        !s.contains("lost=1"),
        "nobody's emulator disturbed no joint: {s}"
    );
    // An emulator that cannot open the services never joins the bus (it exits or keeps waiting).
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !err.contains(": ready"),
        "nobody's emulator joined: {err} (still running: {joined})"
    );
}

fn socket_inodes(pid: i32) -> HashSet<u64> {
    let mut set = HashSet::new();
    for e in std::fs::read_dir(format!("/proc/{pid}/fd"))
        .unwrap()
        .flatten()
    {
        if let Ok(t) = std::fs::read_link(e.path()) {
            let t = t.to_string_lossy().into_owned();
            if let Some(n) = t.strip_prefix("socket:[").and_then(|s| s.strip_suffix(']')) {
                set.insert(n.parse().unwrap());
            }
        }
    }
    set
}

fn net_inodes(pid: i32, table: &str) -> HashSet<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/net/{table}")).unwrap_or_default();
    text.lines()
        .skip(1)
        .filter_map(|l| l.split_whitespace().nth(9)?.parse().ok())
        .collect()
}

/// No TCP/UDP/raw socket at all (listening or not) in the daemon or any emulator; the only sockets
/// are Unix-domain ones (iceoryx2 events).
#[test]
fn no_network_sockets_in_daemon_or_emulators() {
    let _serial = serial();
    let prefix = unique_prefix("rel_net");
    let (d, emus) = start(&prefix);
    let mut pids = vec![("rtmaster".to_string(), d.pid())];
    pids.extend(emus.iter().map(|e| (e.name.clone(), e.pid())));
    let mut report = Vec::new();
    for (name, pid) in &pids {
        let ours = socket_inodes(*pid);
        let unix = net_inodes(*pid, "unix");
        for t in [
            "tcp", "tcp6", "udp", "udp6", "raw", "raw6", "udplite", "udplite6",
        ] {
            let inet = net_inodes(*pid, t);
            let hit: Vec<_> = ours.intersection(&inet).collect();
            assert!(hit.is_empty(), "{name} has a {t} socket: {hit:?}");
        }
        // /proc/net/unix's inode column is the 7th field.
        let unix_text = std::fs::read_to_string(format!("/proc/{pid}/net/unix")).unwrap();
        let unix_inodes: HashSet<u64> = unix_text
            .lines()
            .skip(1)
            .filter_map(|l| l.split_whitespace().nth(6)?.parse().ok())
            .collect();
        let _ = unix;
        let non_unix: Vec<_> = ours.difference(&unix_inodes).collect();
        assert!(
            non_unix.is_empty(),
            "{name}: sockets of another family: {non_unix:?}"
        );
        report.push(format!("{name}: {} unix sockets", ours.len()));
    }
    eprintln!("MEASURED sockets: {}; no TCP/UDP/raw", report.join(", "));
}
