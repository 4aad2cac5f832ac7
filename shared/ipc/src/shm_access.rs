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
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// The iceoryx2 file prefix of every rtmaster process (iceoryx2's default is `iox2_`): all
/// shared-memory files are `/dev/shm/rtmaster_*`.
pub const ICEORYX2_FILE_PREFIX: &str = "rtmaster_";

/// Where POSIX shared memory lives on Linux.
pub const SHM_DIR: &str = "/dev/shm";

const GLOBAL_MGMT_SUFFIX: &str = ".global_mgmt";

/// iceoryx2's configuration (its own config file, if the operator has one) with our prefix.
pub fn iceoryx2_config() -> Config {
    let mut cfg = Config::global_config().clone();
    cfg.global.prefix = FileName::new(ICEORYX2_FILE_PREFIX.as_bytes())
        .expect("ICEORYX2_FILE_PREFIX is a valid file name");
    cfg
}

/// The global management segments of our prefix in `dir` (one per iceoryx2 version).
pub fn global_mgmt_segments(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found: Vec<PathBuf> = entries
        .flatten()
        .filter(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.starts_with(ICEORYX2_FILE_PREFIX) && name.ends_with(GLOBAL_MGMT_SUFFIX)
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
        let ours = touch(&d, "rtmaster_node.0_10_0.global_mgmt", 0o666);
        let other_prefix = touch(&d, "iox2_node.0_10_0.global_mgmt", 0o666);
        let data = touch(&d, "rtmaster_abc.data", 0o640);
        assert_eq!(make_segments_owner_only(&d).unwrap(), vec![ours.clone()]);
        assert_eq!(mode(&ours), 0o600);
        assert_eq!(mode(&other_prefix), 0o666, "another prefix is not ours");
        assert_eq!(mode(&data), 0o640, "only management segments");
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
        let p = touch(&d, "rtmaster_node.0_10_0.global_mgmt", 0o666);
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
    fn the_iceoryx2_config_carries_our_prefix() {
        assert_eq!(
            iceoryx2_config().global.prefix.to_string(),
            ICEORYX2_FILE_PREFIX
        );
    }
}
