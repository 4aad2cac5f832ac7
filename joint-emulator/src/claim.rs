//! A slot has one owner: before it touches the bus, an emulator takes an exclusive `flock` on an
//! owner-only file named after its prefix and joint, and writes its pid into it. The kernel drops
//! the lock when the process dies however it dies, so a dead owner's claim is taken over by the next
//! start without any clean-up; a live owner's claim refuses the newcomer, naming the owner's pid.
//! An orderly exit removes the file. Removing it is safe because a claimant that locked a file
//! checks afterwards that the path still names the inode it locked, and starts over if not.

use rtmaster_shared::bus::shm_access;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

/// Held for the whole life of the process: dropping it (or dying) releases the slot.
pub struct SlotClaim {
    /// The locked file; closing it (after `drop` below) releases the lock.
    _lock: File,
    path: PathBuf,
}

impl Drop for SlotClaim {
    fn drop(&mut self) {
        // Unlink while still holding the lock: whoever opened this inode meanwhile will find that
        // the path no longer names it and retry on a fresh file.
        let _ = std::fs::remove_file(&self.path);
    }
}

/// This user's folder for claims: `claims/` in rtmaster's runtime folder (owner-only, checked by
/// [`shm_access::runtime_dir`]), so another user can neither hold nor fake our claims.
fn claims_dir() -> Result<PathBuf, String> {
    let dir = shm_access::runtime_dir()?.join("claims");
    match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
        Ok(()) => Ok(dir),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(dir),
        Err(e) => Err(format!(
            "{}: cannot create the claims folder: {e}",
            dir.display()
        )),
    }
}

/// Claim `joint` on `prefix` in `dir`. Refused while another live process holds it.
pub fn claim_in(dir: &Path, prefix: &str, joint: &str) -> Result<SlotClaim, String> {
    for (what, v) in [("prefix", prefix), ("joint", joint)] {
        if v.is_empty() || v.starts_with('.') || v.contains('/') {
            return Err(format!("{what} {v:?} cannot name a slot claim file"));
        }
    }
    let path = dir.join(format!("{prefix}.{joint}.claim"));
    // A few rounds at most: each retry means an owner removed the file between our open and lock.
    for _ in 0..8 {
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
            .open(&path)
            .map_err(|e| format!("{}: cannot open the slot claim: {e}", path.display()))?;
        // SAFETY: flock on a descriptor we own.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let err = std::io::Error::last_os_error();
            if err.raw_os_error() != Some(libc::EWOULDBLOCK) {
                return Err(format!(
                    "{}: cannot lock the slot claim: {err}",
                    path.display()
                ));
            }
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            let owner = text.trim();
            return Err(format!(
                "joint {joint:?} on prefix {prefix:?} is already served by another emulator (pid {}); \
                 a slot has one owner: stop that one first (claim {})",
                if owner.is_empty() { "unknown" } else { owner },
                path.display()
            ));
        }
        let locked = file
            .metadata()
            .map_err(|e| format!("{}: {e}", path.display()))?;
        match std::fs::symlink_metadata(&path) {
            Ok(now) if now.ino() == locked.ino() && now.dev() == locked.dev() => {}
            _ => continue,
        }
        let pid = std::process::id();
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)).map(|_| ()))
            .and_then(|()| writeln!(file, "{pid}"))
            .map_err(|e| format!("{}: cannot write the slot claim: {e}", path.display()))?;
        return Ok(SlotClaim { _lock: file, path });
    }
    Err(format!(
        "{}: the slot claim kept changing under us; is another emulator for {joint:?} starting and stopping?",
        path.display()
    ))
}

/// Claim `joint` on `prefix` in this user's claims folder.
pub fn claim(prefix: &str, joint: &str) -> Result<SlotClaim, String> {
    claim_in(&claims_dir()?, prefix, joint)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("rtm-claim-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_held_claim_refuses_a_second_one_naming_the_pid_and_is_free_once_dropped() {
        let d = scratch("held");
        let first = claim_in(&d, "p1", "r_knee_pitch").unwrap();
        let path = d.join("p1.r_knee_pitch.claim");
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.trim(), std::process::id().to_string());
        assert_eq!(
            std::fs::metadata(&path).unwrap().permissions().mode() & 0o777,
            0o600
        );
        // flock belongs to the open file description: a second open in this process conflicts too.
        let e = claim_in(&d, "p1", "r_knee_pitch").err().expect("refused");
        assert!(e.contains(&format!("pid {}", std::process::id())), "{e}");
        assert!(
            claim_in(&d, "p2", "r_knee_pitch").is_ok(),
            "another prefix is another slot"
        );
        assert!(
            claim_in(&d, "p1", "l_knee_pitch").is_ok(),
            "another joint too"
        );
        drop(first);
        assert!(
            claim_in(&d, "p1", "r_knee_pitch").is_ok(),
            "released on drop"
        );
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn a_stale_claim_file_of_a_dead_owner_is_taken_over() {
        let d = scratch("stale");
        std::fs::write(d.join("p.r_hip_pitch.claim"), "999999\n").unwrap();
        let _c = claim_in(&d, "p", "r_hip_pitch").expect("nobody holds the lock");
        let text = std::fs::read_to_string(d.join("p.r_hip_pitch.claim")).unwrap();
        assert_eq!(
            text.trim(),
            std::process::id().to_string(),
            "the new owner's pid only"
        );
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn a_symlinked_claim_is_refused() {
        let d = scratch("link");
        std::os::unix::fs::symlink("/etc/passwd", d.join("p.r_hip_pitch.claim")).unwrap();
        assert!(claim_in(&d, "p", "r_hip_pitch").is_err());
        std::fs::remove_dir_all(d).unwrap();
    }
}
