//! The bus's doorbell: one futex word per leg in a shared page, rung by the master after it
//! published the leg's frame, waited on by the leg's joints.
//!
//! Why not iceoryx2's event: its `notify()` sends one datagram per listener (`sendto` on a Unix
//! socket each), so the master's cycle made six system calls for six joints, and those were most
//! of its cost (docs/performance.md, "Cycle cost"). A futex wakes every waiter of a leg in one
//! `FUTEX_WAKE`, and none at all when no joint sleeps: a joint increments the leg's `waiters`
//! before it sleeps and the master only enters the kernel when that count is non-zero.
//!
//! The lost-wake-up race is the futex's own: the joint reads `seq`, looks for a frame, announces
//! itself in `waiters` and sleeps only while `seq` still holds the value it read (`FUTEX_WAIT`
//! compares atomically); the master publishes, increments `seq`, then reads `waiters`. Both sides
//! order their write before their read (SeqCst), so either the master sees the waiter or the
//! waiter sees the new `seq`.
//!
//! The page is `/dev/shm/<iceoryx2 file prefix><service prefix>.doorbell` (rtmaster's own file
//! prefix, owner-only, so it is covered by the same access rules as iceoryx2's files,
//! [`shm_access`](super::shm_access)). The master opens or creates it and removes it when it is
//! dropped; a joint only opens it and re-opens it if the file it mapped was replaced (a new
//! master after a clean stop), see [`Doorbell::is_current`].
//!
//! The master's lockstep reply wait uses the page too: `replies_polled` says the master is
//! polling its reply subscribers, so a joint need not send the iceoryx2 reply notification (one
//! `sendto` per reply) that would only wake a master that is not asleep.

use super::shm_access;
use crate::config::MAX_LEGS;
use std::ffi::CString;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering::SeqCst, fence};

/// Layout version of the page: a joint of another build refuses a page it cannot read.
const MAGIC: u64 = 0x7274_6d5f_6462_0001;

/// One leg's bell, on its own cache line (the master writes every leg's each cycle).
#[repr(C, align(64))]
struct Bell {
    /// Incremented after each frame published for the leg: the futex word.
    seq: AtomicU32,
    /// Joints of the leg asleep (or about to be) on `seq`.
    waiters: AtomicU32,
}

#[repr(C, align(64))]
struct Page {
    magic: AtomicU64,
    /// Non-zero while the master polls its reply subscribers (lockstep).
    replies_polled: AtomicU32,
    frames: [Bell; MAX_LEGS],
}

const PAGE_LEN: usize = 4096;
const _: () = assert!(std::mem::size_of::<Page>() <= PAGE_LEN);

/// What ended a [`Doorbell::wait`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rung {
    /// `seq` moved on from the value given: a frame was published.
    Yes,
    TimedOut,
    /// A signal (a stop request is seen at once).
    Interrupted,
}

/// A mapped doorbell page.
#[derive(Debug)]
pub struct Doorbell {
    page: *mut Page,
    fd: i32,
    path: String,
    owner: bool,
}

// SAFETY: the page is only accessed through atomics; the mapping lives as long as the value.
unsafe impl Send for Doorbell {}
// SAFETY: as above.
unsafe impl Sync for Doorbell {}

/// The page's path for a service prefix (`bus.service_prefix`).
pub fn path(service_prefix: &str) -> String {
    format!(
        "{}/{}{service_prefix}.doorbell",
        shm_access::SHM_DIR,
        shm_access::iceoryx2_file_prefix()
    )
}

fn os_err(what: &str, path: &str) -> String {
    format!("{path}: {what}: {}", std::io::Error::last_os_error())
}

fn futex(word: &AtomicU32, op: i32, val: u32, timeout: *const libc::timespec) -> libc::c_long {
    // SAFETY: `word` is a valid, aligned u32 in a shared mapping; the timeout pointer is null or
    // valid; the unused arguments are ignored by FUTEX_WAIT and FUTEX_WAKE.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            op,
            val,
            timeout,
            std::ptr::null::<u32>(),
            0u32,
        )
    }
}

impl Doorbell {
    /// The master: open the page a predecessor left (joints already waiting on it keep working)
    /// or create it.
    ///
    /// The master holds an exclusive `flock` on its page while it lives, so a page nobody holds
    /// is a killed master's: those of this user (other prefixes too, older than
    /// [`STALE_AFTER_S`]) are removed here, as iceoryx2 cleans up dead nodes' files.
    pub fn create(service_prefix: &str) -> Result<Doorbell, String> {
        let bell = Doorbell::map(&path(service_prefix), true)?;
        // SAFETY: our own open descriptor. Not holding it (another master has this prefix) is not
        // an error here: the status service refuses that master (services::master_status).
        unsafe { libc::flock(bell.fd, libc::LOCK_EX | libc::LOCK_NB) };
        remove_stale(std::path::Path::new(shm_access::SHM_DIR), &bell.path);
        Ok(bell)
    }

    /// A joint or a tool: the page must exist and carry this build's layout. An error ending in
    /// `DoesNotExist` means the master has not created it yet (worth retrying, as for a service).
    pub fn open(service_prefix: &str) -> Result<Doorbell, String> {
        Doorbell::map(&path(service_prefix), false)
    }

    fn map(path: &str, owner: bool) -> Result<Doorbell, String> {
        let c = CString::new(path).map_err(|_| format!("{path:?}: not a file name"))?;
        let flags = libc::O_RDWR
            | libc::O_NOFOLLOW
            | libc::O_CLOEXEC
            | if owner { libc::O_CREAT } else { 0 };
        // SAFETY: valid C string; the mode is only used with O_CREAT.
        let fd = unsafe { libc::open(c.as_ptr(), flags, 0o600 as libc::c_uint) };
        if fd < 0 {
            if std::io::Error::last_os_error().raw_os_error() == Some(libc::ENOENT) {
                return Err(format!("doorbell {path}: DoesNotExist"));
            }
            return Err(os_err("cannot open the doorbell", path));
        }
        let fail = |msg: String| {
            // SAFETY: our own descriptor, closed once.
            unsafe { libc::close(fd) };
            Err(msg)
        };
        // SAFETY: zeroed stat is a valid out-value; fd is open.
        let mut st: libc::stat = unsafe { std::mem::zeroed() };
        if unsafe { libc::fstat(fd, &mut st) } != 0 {
            return fail(os_err("fstat", path));
        }
        // SAFETY: getuid cannot fail.
        let me = unsafe { libc::getuid() };
        if st.st_uid != me || st.st_mode & libc::S_IFMT != libc::S_IFREG || st.st_mode & 0o077 != 0
        {
            return fail(format!(
                "{path}: the doorbell must be a regular file of uid {me} with mode 0600, but it is \
                 uid {} mode {:o}: someone else could ring or block our bus; remove it when no \
                 rtmaster runs",
                st.st_uid,
                st.st_mode & 0o7777
            ));
        }
        if (st.st_size as usize) < PAGE_LEN {
            if !owner {
                return fail(format!("doorbell {path} not sized yet: DoesNotExist"));
            }
            // SAFETY: fd is open for writing.
            if unsafe { libc::ftruncate(fd, PAGE_LEN as libc::off_t) } != 0 {
                return fail(os_err("ftruncate", path));
            }
        }
        // SAFETY: a fresh shared mapping of the file's first page; checked for failure.
        let p = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                PAGE_LEN,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                fd,
                0,
            )
        };
        if p == libc::MAP_FAILED {
            return fail(os_err("mmap", path));
        }
        let page = p.cast::<Page>();
        let bell = Doorbell {
            page,
            fd,
            path: path.to_string(),
            owner,
        };
        let magic = &bell.page().magic;
        if owner {
            // A fresh file is zeroed: every counter starts at 0 (ftruncate), and a predecessor's
            // counts are kept so that waiting joints still compare against the right value.
            magic.store(MAGIC, SeqCst);
            bell.page().replies_polled.store(0, SeqCst);
        } else {
            match magic.load(SeqCst) {
                MAGIC => {}
                0 => return Err(format!("doorbell {path} not initialised yet: DoesNotExist")),
                other => {
                    return Err(format!(
                        "doorbell {path}: layout {other:#x}, this build reads {MAGIC:#x}: \
                         another rtmaster build runs on this prefix"
                    ));
                }
            }
        }
        Ok(bell)
    }

    fn page(&self) -> &Page {
        // SAFETY: mapped for the lifetime of self; only atomics inside.
        unsafe { &*self.page }
    }

    /// The leg's ring count now (a joint reads it before it looks for frames, see [`Doorbell::wait`]).
    pub fn seq(&self, leg: usize) -> u32 {
        self.page().frames[leg].seq.load(SeqCst)
    }

    /// The master, after publishing leg `leg`'s frame: wake its joints. A system call only if a
    /// joint sleeps.
    pub fn ring(&self, leg: usize) {
        let b = &self.page().frames[leg];
        b.seq.fetch_add(1, SeqCst);
        if b.waiters.load(SeqCst) > 0 {
            futex(&b.seq, libc::FUTEX_WAKE, i32::MAX as u32, std::ptr::null());
        }
    }

    /// A joint: sleep until the leg is rung after `seen` (its [`Doorbell::seq`] read before the
    /// joint last looked for frames) or `timeout_ns` passes. Returns at once if it already was.
    pub fn wait(&self, leg: usize, seen: u32, timeout_ns: u64) -> Rung {
        let b = &self.page().frames[leg];
        b.waiters.fetch_add(1, SeqCst);
        let rung = if b.seq.load(SeqCst) != seen {
            Rung::Yes
        } else {
            let ts = libc::timespec {
                tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
                tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
            };
            let rc = futex(&b.seq, libc::FUTEX_WAIT, seen, &ts);
            let errno = std::io::Error::last_os_error().raw_os_error();
            if rc == 0 || errno == Some(libc::EAGAIN) || b.seq.load(SeqCst) != seen {
                Rung::Yes
            } else if errno == Some(libc::ETIMEDOUT) {
                Rung::TimedOut
            } else {
                Rung::Interrupted
            }
        };
        b.waiters.fetch_sub(1, SeqCst);
        rung
    }

    /// The master (lockstep): it polls its reply subscribers from now on, until
    /// [`Doorbell::replies_unpolled`].
    pub fn replies_polled(&self) {
        self.page().replies_polled.store(1, SeqCst);
    }

    /// The master is about to sleep on the reply event: from now on joints notify it. The caller
    /// looks at its subscribers once more after this call (a reply published before it was not
    /// notified).
    pub fn replies_unpolled(&self) {
        self.page().replies_polled.store(0, SeqCst);
        fence(SeqCst);
    }

    /// A joint, after publishing its reply (lockstep): does the master need the reply event? False
    /// while it polls, true otherwise (also for a master that never says, such as an EtherCAT
    /// segment relaying frames).
    pub fn reply_needs_event(&self) -> bool {
        fence(SeqCst);
        self.page().replies_polled.load(SeqCst) == 0
    }

    /// False if the file was removed or replaced since it was mapped (the master stopped; a new
    /// one may have created another): a joint then opens the doorbell again.
    pub fn is_current(&self) -> bool {
        let Ok(c) = CString::new(self.path.as_str()) else {
            return false;
        };
        // SAFETY: zeroed stats are valid out-values; valid path and descriptor.
        let (mut a, mut b): (libc::stat, libc::stat) = unsafe { std::mem::zeroed() };
        let named = unsafe { libc::stat(c.as_ptr(), &mut a) } == 0;
        let mapped = unsafe { libc::fstat(self.fd, &mut b) } == 0;
        named && mapped && a.st_dev == b.st_dev && a.st_ino == b.st_ino
    }

    pub fn path(&self) -> &str {
        &self.path
    }
}

/// A page younger than this is never taken for stale: its master may be between creating it and
/// locking it.
pub const STALE_AFTER_S: i64 = 10;

/// Removes this user's doorbell pages in `dir` (except `keep`) that no master holds and that are
/// older than [`STALE_AFTER_S`]. Returns the paths removed.
pub fn remove_stale(dir: &std::path::Path, keep: &str) -> Vec<String> {
    let prefix = shm_access::iceoryx2_file_prefix();
    let mut removed = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return removed;
    };
    let now_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64);
    // SAFETY: getuid cannot fail.
    let me = unsafe { libc::getuid() };
    for e in entries.flatten() {
        let name = e.file_name();
        let name = name.to_string_lossy();
        let path = e.path().display().to_string();
        if !name.starts_with(&prefix) || !name.ends_with(".doorbell") || path == keep {
            continue;
        }
        let Ok(c) = CString::new(path.as_str()) else {
            continue;
        };
        // SAFETY: valid C string.
        let fd = unsafe {
            libc::open(
                c.as_ptr(),
                libc::O_RDWR | libc::O_NOFOLLOW | libc::O_CLOEXEC,
            )
        };
        if fd < 0 {
            continue;
        }
        // SAFETY: zeroed stats are valid out-values; fd is open; valid path.
        let (mut st, mut named): (libc::stat, libc::stat) = unsafe { std::mem::zeroed() };
        let stale = unsafe { libc::fstat(fd, &mut st) } == 0
            && st.st_uid == me
            && st.st_mode & libc::S_IFMT == libc::S_IFREG
            && now_s - st.st_mtime > STALE_AFTER_S
            && unsafe { libc::flock(fd, libc::LOCK_EX | libc::LOCK_NB) } == 0
            && unsafe { libc::stat(c.as_ptr(), &mut named) } == 0
            && named.st_ino == st.st_ino;
        // SAFETY: valid C string; our own descriptor, closed once (releasing the lock).
        unsafe {
            if stale && libc::unlink(c.as_ptr()) == 0 {
                removed.push(path);
            }
            libc::close(fd);
        }
    }
    removed
}

impl Drop for Doorbell {
    fn drop(&mut self) {
        if self.owner && self.is_current() {
            // Removed with the master's services; joints still mapping it see `is_current` false.
            if let Ok(c) = CString::new(self.path.as_str()) {
                // SAFETY: valid C string.
                unsafe { libc::unlink(c.as_ptr()) };
            }
        }
        // SAFETY: our own mapping and descriptor, released once.
        unsafe {
            libc::munmap(self.page.cast(), PAGE_LEN);
            libc::close(self.fd);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn prefix(name: &str) -> String {
        format!("dbtest-{name}-{}", std::process::id())
    }

    #[test]
    fn a_ring_wakes_a_sleeper_and_a_missed_ring_is_seen_at_once() {
        let p = prefix("wake");
        assert!(
            Doorbell::open(&p).unwrap_err().ends_with("DoesNotExist"),
            "no master yet"
        );
        let master = Doorbell::create(&p).unwrap();
        let joint = Doorbell::open(&p).unwrap();
        let seen = joint.seq(1);
        master.ring(1);
        assert_eq!(
            joint.wait(1, seen, 1_000_000_000),
            Rung::Yes,
            "rung before the wait"
        );
        let seen = joint.seq(1);
        assert_eq!(joint.wait(1, seen, 2_000_000), Rung::TimedOut);
        assert_eq!(
            joint.wait(0, joint.seq(0), 1_000_000),
            Rung::TimedOut,
            "legs are apart"
        );
        std::thread::scope(|s| {
            let t = s.spawn(|| joint.wait(1, seen, 5_000_000_000));
            std::thread::sleep(Duration::from_millis(20));
            master.ring(1);
            assert_eq!(t.join().unwrap(), Rung::Yes);
        });
        let path = master.path().to_string();
        assert!(joint.is_current());
        drop(master);
        assert!(
            !std::path::Path::new(&path).exists(),
            "the master removes it"
        );
        assert!(!joint.is_current(), "a joint sees it went");
    }

    #[test]
    fn joints_notify_replies_only_when_the_master_does_not_poll() {
        let p = prefix("poll");
        let master = Doorbell::create(&p).unwrap();
        let joint = Doorbell::open(&p).unwrap();
        assert!(joint.reply_needs_event());
        master.replies_polled();
        assert!(!joint.reply_needs_event());
        master.replies_unpolled();
        assert!(joint.reply_needs_event());
    }

    #[test]
    fn a_killed_masters_page_is_removed_a_held_or_young_one_is_not() {
        let dir = std::path::Path::new(shm_access::SHM_DIR);
        let old_path = path(&prefix("stale"));
        let young_path = path(&prefix("young"));
        for p in [&old_path, &young_path] {
            std::fs::write(p, vec![0u8; PAGE_LEN]).unwrap();
        }
        let held = Doorbell::create(&prefix("held")).unwrap();
        // Ten minutes old: a killed master's (no lock) and one whose master lives (locked).
        let old = libc::timespec {
            tv_sec: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_secs() as libc::time_t
                - 600,
            tv_nsec: 0,
        };
        for p in [old_path.as_str(), held.path()] {
            let c = CString::new(p).unwrap();
            // SAFETY: valid path and times.
            assert_eq!(
                unsafe { libc::utimensat(libc::AT_FDCWD, c.as_ptr(), [old, old].as_ptr(), 0) },
                0
            );
        }
        let removed = remove_stale(dir, "");
        assert!(removed.contains(&old_path), "{removed:?}");
        assert!(!std::path::Path::new(&old_path).exists());
        assert!(
            std::path::Path::new(&young_path).exists(),
            "young: its master may be starting"
        );
        assert!(
            std::path::Path::new(held.path()).exists(),
            "held by a live master"
        );
        std::fs::remove_file(&young_path).unwrap();
    }

    #[test]
    fn a_page_of_another_layout_or_mode_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let p = prefix("layout");
        let file = path(&p);
        std::fs::write(&file, vec![0xffu8; PAGE_LEN]).unwrap();
        std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o600)).unwrap();
        let e = Doorbell::open(&p).unwrap_err();
        assert!(e.contains("layout") && e.contains(&file), "{e}");
        std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = Doorbell::open(&p).unwrap_err();
        assert!(e.contains("mode 644") && e.contains(&file), "{e}");
        std::fs::remove_file(&file).unwrap();
    }
}
