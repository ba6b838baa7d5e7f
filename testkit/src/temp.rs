//! A fresh directory per test.

use std::ffi::OsStr;
use std::ops::Deref;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A fresh, empty directory `<parent>/<tag>-<pid>-<n>` (n counts the directories of this
/// process), removed when dropped unless the test is failing: then it is kept, and its path
/// printed. Dereferences to its [`Path`] (and is `AsRef<Path>` and `AsRef<OsStr>`). Made by [`temp_dir!`](crate::temp_dir) under cargo's
/// per-target temp dir.
#[derive(Debug)]
pub struct TempDir {
    path: PathBuf,
}

impl TempDir {
    /// A fresh directory in `parent` (created if missing).
    pub fn new(parent: impl AsRef<Path>, tag: &str) -> Self {
        static N: AtomicUsize = AtomicUsize::new(0);
        let n = N.fetch_add(1, Ordering::SeqCst);
        let path = parent.as_ref().join(format!("{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).unwrap_or_else(|e| panic!("cannot create {}: {e}", path.display()));
        TempDir { path }
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The directory, kept after the test.
    pub fn keep(self) -> PathBuf {
        let path = self.path.clone();
        std::mem::forget(self);
        path
    }
}

impl Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<Path> for TempDir {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

/// For `Command::arg(&dir)`.
impl AsRef<OsStr> for TempDir {
    fn as_ref(&self) -> &OsStr {
        self.path.as_os_str()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("(test files kept in {})", self.path.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}

/// `temp_dir!(tag)`: a fresh [`TempDir`] `<CARGO_TARGET_TMPDIR>/<test crate>/<tag>-<pid>-<n>`,
/// for the integration test (or bench) that expands it (cargo sets `CARGO_TARGET_TMPDIR` for
/// those only).
#[macro_export]
macro_rules! temp_dir {
    ($tag:expr) => {
        $crate::TempDir::new(
            ::std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(env!("CARGO_CRATE_NAME")),
            $tag,
        )
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_temp_dir_is_fresh_and_goes_away() {
        let parent = std::env::temp_dir().join(format!("testkit-unit-{}", std::process::id()));
        let a = TempDir::new(&parent, "a");
        let b = TempDir::new(&parent, "a");
        assert_ne!(a.path(), b.path());
        std::fs::write(a.join("f"), b"x").expect("writing into the temp dir");
        let path = a.path().to_path_buf();
        drop(a);
        assert!(!path.exists());
        let kept = b.keep();
        assert!(kept.is_dir());
        std::fs::remove_dir_all(&parent).expect("cleaning up");
    }
}
