//! Who may touch rtmaster's iceoryx2 files.
//!
//! iceoryx2 makes every service file owner-only, except one: the global management segment
//! (`/dev/shm/<prefix>node.<version>.global_mgmt`, a node counter), which it creates mode 0666 on
//! purpose so that all users of one iceoryx2 prefix can share it. Another local user could then
//! write to it or truncate it and disturb node creation. rtmaster therefore runs iceoryx2 under
//! its own file prefix, so the segment is rtmaster's alone, refuses a segment another user
//! created (checked before and after the node is created), and narrows its own to 0600 once the
//! node exists. Left open: iceoryx2 sets 0666 itself a moment before our chmod; a descriptor
//! another user opens in that window keeps its access.

use iceoryx2::prelude::{Config, FileName, SemanticString};
use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// The iceoryx2 file prefix of every rtmaster process of this user (iceoryx2's default is
/// `iox2_`): all its shared-memory files are `/dev/shm/rtmaster_<uid>_*`. Per user, so that users
/// never share a segment: root's management segment, which outlives its runs, cannot lock another
/// user out of rtmaster (issue 13.6).
pub fn iceoryx2_file_prefix() -> String {
    format!("rtmaster_{}_", my_uid())
}

/// Where POSIX shared memory lives on Linux.
pub const SHM_DIR: &str = "/dev/shm";

const GLOBAL_MGMT_SUFFIX: &str = ".global_mgmt";

/// This user's rtmaster runtime folder, `/tmp/rtmaster-<uid>`: iceoryx2's node and service files
/// (`iceoryx2/`) and the emulators' slot claims live here. Created 0700; refused if it is a
/// symlink, not this user's, or open to others, since whoever controls it could hold or fake our
/// claims and services. A fixed path, not `$XDG_RUNTIME_DIR`: a login shell and a systemd unit of
/// one user must find the same bus.
pub fn runtime_dir() -> Result<PathBuf, String> {
    let uid = my_uid();
    let dir = PathBuf::from(format!("/tmp/rtmaster-{uid}"));
    match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => {
            return Err(format!(
                "{}: cannot create rtmaster's runtime folder: {e}",
                dir.display()
            ));
        }
    }
    let meta = std::fs::symlink_metadata(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let kind = if meta.file_type().is_symlink() {
        "a symlink"
    } else if meta.is_dir() {
        "a folder"
    } else {
        "a file"
    };
    if !meta.is_dir() || meta.uid() != uid || meta.permissions().mode() & 0o077 != 0 {
        return Err(format!(
            "{}: rtmaster's runtime folder must be a folder of uid {uid} with mode 0700, but it is \
             {kind} of uid {} with mode {:o}: someone else could reach our bus through it; remove it \
             when no rtmaster runs",
            dir.display(),
            meta.uid(),
            meta.permissions().mode() & 0o7777
        ));
    }
    Ok(dir)
}

/// iceoryx2's configuration (its own config file, if the operator has one) with this user's file
/// prefix and its root folder inside [`runtime_dir`] (iceoryx2's default, `/tmp/iceoryx2/`, is
/// created 0750 by whoever runs first, and then nobody else can use it).
pub fn iceoryx2_config() -> Result<Config, String> {
    let mut cfg = Config::global_config().clone();
    let prefix = iceoryx2_file_prefix();
    cfg.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| format!("iceoryx2 file prefix {prefix:?}: {e:?}"))?;
    let root = format!("{}/iceoryx2/", runtime_dir()?.display());
    // iceoryx2's `Path`, built through its `SemanticString` constructor (type from the setter).
    let root_path = SemanticString::new(root.as_bytes())
        .map_err(|e| format!("iceoryx2 root {root:?}: {e:?}"))?;
    cfg.global.set_root_path(&root_path);
    Ok(cfg)
}

/// The global management segments of our prefix in `dir` (one per iceoryx2 version).
pub fn global_mgmt_segments(dir: &Path) -> Vec<PathBuf> {
    let prefix = iceoryx2_file_prefix();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found: Vec<PathBuf> = entries
        .flatten()
        .filter(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.starts_with(&prefix) && name.ends_with(GLOBAL_MGMT_SUFFIX)
        })
        .map(|e| e.path())
        .collect();
    found.sort();
    found
}

fn my_uid() -> u32 {
    // SAFETY: getuid has no preconditions and cannot fail.
    unsafe { libc::getuid() }
}

/// Refuses to start on a segment another user created: whoever owns it can change its
/// permissions, write to it or truncate it under us.
pub fn refuse_foreign_segments(dir: &Path) -> Result<(), String> {
    let me = my_uid();
    for path in global_mgmt_segments(dir) {
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        if meta.uid() != me {
            return Err(format!(
                "{}: iceoryx2's management segment belongs to uid {}, not to this user (uid {me}): \
                 another user could disturb rtmaster's shared memory; remove the file (as that user \
                 or root) when no rtmaster runs",
                path.display(),
                meta.uid()
            ));
        }
    }
    Ok(())
}

/// Narrows our own segments to 0600 and refuses a foreign one (one created by another user
/// between [`refuse_foreign_segments`] and the node's creation). Returns the files changed.
pub fn make_segments_owner_only(dir: &Path) -> Result<Vec<PathBuf>, String> {
    refuse_foreign_segments(dir)?;
    let me = my_uid();
    let mut changed = Vec::new();
    for path in global_mgmt_segments(dir) {
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        if meta.uid() != me || !meta.is_file() || meta.permissions().mode() & 0o077 == 0 {
            continue;
        }
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600))
            .map_err(|e| format!("{}: cannot make it owner-only: {e}", path.display()))?;
        changed.push(path);
    }
    Ok(changed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("rtm-shm-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn touch(dir: &Path, name: &str, mode: u32) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, b"x").unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
        p
    }

    fn mode(p: &Path) -> u32 {
        std::fs::metadata(p).unwrap().permissions().mode() & 0o777
    }

    #[test]
    fn our_world_writable_segment_becomes_owner_only_and_nothing_else_is_touched() {
        let d = scratch("narrow");
        let ours = touch(
            &d,
            &format!("{}node.0_10_0.global_mgmt", iceoryx2_file_prefix()),
            0o666,
        );
        let other_prefix = touch(&d, "iox2_node.0_10_0.global_mgmt", 0o666);
        let data = touch(&d, &format!("{}abc.data", iceoryx2_file_prefix()), 0o640);
        let other_user = touch(&d, "rtmaster_4242_node.0_10_0.global_mgmt", 0o666);
        assert_eq!(make_segments_owner_only(&d).unwrap(), vec![ours.clone()]);
        assert_eq!(mode(&ours), 0o600);
        assert_eq!(mode(&other_prefix), 0o666, "another prefix is not ours");
        assert_eq!(mode(&data), 0o640, "only management segments");
        assert_eq!(
            mode(&other_user),
            0o666,
            "another user's prefix is not ours"
        );
        assert!(
            make_segments_owner_only(&d).unwrap().is_empty(),
            "idempotent"
        );
        assert!(refuse_foreign_segments(&d).is_ok(), "our own file is fine");
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn a_segment_of_another_user_is_refused_naming_file_and_owner() {
        if my_uid() != 0 {
            eprintln!("not root: cannot give a file to another user here; part skipped");
            return;
        }
        let d = scratch("foreign");
        let p = touch(
            &d,
            &format!("{}node.0_10_0.global_mgmt", iceoryx2_file_prefix()),
            0o666,
        );
        std::os::unix::fs::chown(&p, Some(65534), Some(65534)).unwrap();
        let e = refuse_foreign_segments(&d).unwrap_err();
        assert!(e.contains(&p.display().to_string()), "{e}");
        assert!(e.contains("uid 65534"), "{e}");
        assert!(
            make_segments_owner_only(&d).is_err(),
            "refused after creation too"
        );
        assert_eq!(mode(&p), 0o666, "and never chmod theirs");
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn the_iceoryx2_config_carries_this_users_prefix_and_root() {
        let cfg = iceoryx2_config().unwrap();
        let prefix = cfg.global.prefix.to_string();
        assert_eq!(prefix, format!("rtmaster_{}_", my_uid()));
        let root = cfg.global.root_path().to_string();
        assert_eq!(root, format!("/tmp/rtmaster-{}/iceoryx2/", my_uid()));
        let meta = std::fs::symlink_metadata(runtime_dir().unwrap()).unwrap();
        assert_eq!(meta.permissions().mode() & 0o777, 0o700);
    }
}
