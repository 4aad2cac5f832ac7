//! Creating and opening log files so that nobody else can read them and nothing is overwritten
//! or followed by accident.
//!
//! A log holds the robot's configuration and every state: files are created 0600 and folders 0700
//! whatever the umask (set explicitly after creation: a umask of 000 gave 0666 / 0777 before).
//! New files are created with `O_EXCL | O_NOFOLLOW`: an existing file or a planted symlink is an
//! error, never truncated or written through.

use std::fs::{File, OpenOptions};
use std::io;
use std::os::fd::AsRawFd;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// Mode of every log file we create.
pub const FILE_MODE: u32 = 0o600;
/// Mode of every folder we create for logs.
pub const DIR_MODE: u32 = 0o700;

fn flock(file: &File, op: i32) -> bool {
    // SAFETY: flock on a descriptor we own; it only changes the lock state.
    unsafe { libc::flock(file.as_raw_fd(), op) == 0 }
}

/// Takes an exclusive lock on `file` without waiting; `false` if another open file holds it.
pub fn lock_exclusive(file: &File) -> bool {
    flock(file, libc::LOCK_EX | libc::LOCK_NB)
}

/// The writer's side: waits for the lock (a salvager probing a just-created, empty file holds it
/// for microseconds). `Err` where the file system has no locks (then a salvager elsewhere could
/// take the file: the caller warns).
pub fn lock_for_writing(file: &File) -> std::io::Result<()> {
    if flock(file, libc::LOCK_EX) {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Creates `path`, which must not exist (not even as a dangling symlink), with exactly `mode`.
pub fn create_new(path: &Path, mode: u32) -> io::Result<File> {
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .create_new(true)
        .mode(mode)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(path)?;
    // The umask took bits away at creation; put back exactly what was asked.
    file.set_permissions(std::fs::Permissions::from_mode(mode))?;
    Ok(file)
}

/// Creates the temporary file `tmp` (see [`create_new`]); a stale one, whose writer died (nobody
/// holds its lock), is replaced, a live one refused.
pub fn create_replacing_stale(tmp: &Path, mode: u32) -> Result<File, String> {
    let e = |x: io::Error| format!("{}: create: {x}", tmp.display());
    match create_new(tmp, mode) {
        Ok(f) => Ok(f),
        Err(x) if x.kind() == io::ErrorKind::AlreadyExists => {
            let stale = open_regular_nofollow(tmp).map_err(e)?;
            if !lock_exclusive(&stale) {
                return Err(format!(
                    "{}: another process is writing this file",
                    tmp.display()
                ));
            }
            std::fs::remove_file(tmp).map_err(e)?;
            create_new(tmp, mode).map_err(e)
        }
        Err(x) => Err(e(x)),
    }
}

/// Opens an existing regular file for reading without following a symlink at its last component
/// (`ELOOP` then), nor blocking on a FIFO.
pub fn open_regular_nofollow(path: &Path) -> io::Result<File> {
    let file = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC | libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| {
            if e.raw_os_error() == Some(libc::ELOOP) {
                io::Error::other("a symbolic link: not followed")
            } else {
                e
            }
        })?;
    if !file.metadata()?.file_type().is_file() {
        return Err(io::Error::other("not a regular file"));
    }
    Ok(file)
}

/// Creates `dir` and any missing parent, each new one with [`DIR_MODE`]; returns the folders it
/// created, deepest last (so a failed start can remove exactly those).
pub fn create_dirs(dir: &Path) -> io::Result<Vec<PathBuf>> {
    let mut missing = Vec::new();
    let mut d = dir;
    while !d.as_os_str().is_empty() && std::fs::symlink_metadata(d).is_err() {
        missing.push(d.to_path_buf());
        match d.parent() {
            Some(p) => d = p,
            None => break,
        }
    }
    missing.reverse();
    let mut created = Vec::new();
    for d in missing {
        match std::fs::DirBuilder::new().mode(DIR_MODE).create(&d) {
            Ok(()) => {
                std::fs::set_permissions(&d, std::fs::Permissions::from_mode(DIR_MODE))?;
                created.push(d);
            }
            // Created by someone else in between: theirs, not ours to remove or chmod.
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(e),
        }
    }
    if !dir.is_dir() {
        return Err(io::Error::other(format!("{}: not a folder", dir.display())));
    }
    Ok(created)
}

/// Removes the folders [`create_dirs`] created if they are still empty, deepest first.
pub fn remove_created_dirs(created: &[PathBuf]) {
    for d in created.iter().rev() {
        let _ = std::fs::remove_dir(d);
    }
}

/// Makes a rename or creation in `dir` durable.
pub fn fsync_dir(dir: &Path) -> io::Result<()> {
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    File::open(dir)?.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::MetadataExt;

    fn umask(m: u32) -> u32 {
        // SAFETY: umask only swaps the process's file-creation mask.
        unsafe { libc::umask(m as libc::mode_t) as u32 }
    }

    #[test]
    fn files_and_folders_get_their_mode_whatever_the_umask_and_nothing_is_overwritten() {
        let root = std::env::temp_dir().join(format!("rtm-files-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        // Other tests of this binary create files too: the mask is restored at once, and a
        // mask of 000 only adds bits to what they create.
        let old = umask(0o000);
        let created = create_dirs(&root.join("a").join("b"));
        let file = created
            .as_ref()
            .ok()
            .map(|_| create_new(&root.join("a").join("b").join("x.mcap"), FILE_MODE));
        umask(old);
        let created = created.unwrap();
        file.unwrap().unwrap();
        assert_eq!(
            created,
            vec![root.clone(), root.join("a"), root.join("a/b")]
        );
        for d in &created {
            assert_eq!(std::fs::metadata(d).unwrap().mode() & 0o7777, DIR_MODE);
        }
        let x = root.join("a/b/x.mcap");
        assert_eq!(std::fs::metadata(&x).unwrap().mode() & 0o7777, FILE_MODE);
        let e = create_new(&x, FILE_MODE).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::AlreadyExists, "never truncated");
        let link = root.join("a/b/link.mcap");
        std::os::unix::fs::symlink(&x, &link).unwrap();
        assert!(create_new(&link, FILE_MODE).is_err(), "not written through");
        let e = open_regular_nofollow(&link).unwrap_err();
        assert!(e.to_string().contains("symbolic link"), "{e}");
        assert!(open_regular_nofollow(&x).is_ok());
        std::fs::remove_file(&link).unwrap();
        std::fs::remove_file(&x).unwrap();
        remove_created_dirs(&created);
        assert!(!root.exists());
    }
}
