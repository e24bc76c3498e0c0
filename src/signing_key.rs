//! The permissions of a `--signing-key` file. The key signs arm, disarm and failure
//! commands, so a key file other users can read lets them fly the team: warn about it as
//! ssh does about a private key (ssh refuses such a key; we warn, see docs/security.md).

use std::os::unix::fs::PermissionsExt;
use std::path::Path;

/// Mode bits that open a key file to its group or to other users.
const OPEN_BITS: u32 = 0o077;

/// Warns when the key file at `path` is open to its group or others. Through the log when
/// one is set up (fly, sitl), else on stderr. A file that cannot be read is left to the
/// key loader, whose error names it.
pub fn warn_if_exposed(path: &Path) {
    let Some(warning) = exposure(path) else {
        return;
    };
    if tracing::dispatcher::has_been_set() {
        tracing::warn!("{warning}");
    } else {
        eprintln!("warning: {warning}");
    }
}

fn exposure(path: &Path) -> Option<String> {
    let mode = std::fs::metadata(path).ok()?.permissions().mode() & 0o777;
    (mode & OPEN_BITS != 0).then(|| {
        format!(
            "signing key {}: permissions {mode:04o} are too open: its group or other users can \
             read the key and sign commands with it; make it private with `chmod 600 {}`",
            path.display(),
            path.display()
        )
    })
}
