//! Output files of the command-line tools (`--output`, `--save`, …): an existing file is never
//! overwritten without `--force`, a missing folder is an error (never created), and a failed
//! run leaves nothing behind — the output is written to a temporary file beside it and renamed
//! over the destination only when the run succeeded ([`AtomicOutput::commit`]); dropped
//! uncommitted, the temporary file is removed.

use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

/// Check that `path` may be written by a command's `flag`: its folder exists (it is never
/// created), and the file does not exist unless `force`. Nothing is created.
pub fn check_output(path: &Path, flag: &str, force: bool) -> anyhow::Result<()> {
    path.file_name()
        .with_context(|| format!("{flag} {}: not a file name", path.display()))?;
    let dir = folder_of(path);
    match std::fs::metadata(&dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => bail!(
            "cannot write {flag} {}: {} is not a folder",
            path.display(),
            dir.display()
        ),
        Err(e) => bail!(
            "cannot write {flag} {}: its folder {} does not exist ({e}); create it first",
            path.display(),
            dir.display()
        ),
    }
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => bail!("cannot write {flag} {}: it is a folder", path.display()),
        Ok(_) if !force => bail!(
            "refusing to overwrite {} ({flag}): it exists; give --force to overwrite it",
            path.display()
        ),
        _ => Ok(()),
    }
}

/// The folder `path` is in (`.` for a bare file name).
fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// The temporary file `path` is written to before [`AtomicOutput::commit`]: hidden, beside it,
/// with the process id.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// An output being written: a temporary file beside the destination, renamed over it by
/// [`AtomicOutput::commit`] and removed if dropped before.
#[derive(Debug)]
pub struct AtomicOutput {
    dest: PathBuf,
    tmp: PathBuf,
    committed: bool,
}

impl AtomicOutput {
    /// Check `path` with [`check_output`] and reserve its temporary file (not yet created:
    /// [`AtomicOutput::create`] creates it, or a writer that takes a path, such as Rerun's, is
    /// given [`AtomicOutput::temp`]).
    pub fn new(path: &Path, flag: &str, force: bool) -> anyhow::Result<Self> {
        check_output(path, flag, force)?;
        Ok(Self {
            dest: path.to_path_buf(),
            tmp: temp_path(path),
            committed: false,
        })
    }

    /// [`AtomicOutput::new`], and create the temporary file.
    pub fn create(path: &Path, flag: &str, force: bool) -> anyhow::Result<(Self, File)> {
        let out = Self::new(path, flag, force)?;
        let f = File::create(&out.tmp)
            .with_context(|| format!("cannot write {flag} {}", path.display()))?;
        Ok((out, f))
    }

    /// The temporary file.
    pub fn temp(&self) -> &Path {
        &self.tmp
    }

    /// The destination.
    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Rename the temporary file over the destination.
    pub fn commit(mut self) -> anyhow::Result<()> {
        std::fs::rename(&self.tmp, &self.dest).with_context(|| {
            format!(
                "cannot rename {} to {}",
                self.tmp.display(),
                self.dest.display()
            )
        })?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for AtomicOutput {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn existing_files_need_force_and_missing_folders_are_errors() {
        let dir = tempfile::tempdir().expect("temp dir");
        let p = dir.path().join("out.txt");
        check_output(&p, "--output", false).expect("a new file");
        std::fs::write(&p, b"old").expect("write");
        let err = check_output(&p, "--output", false).expect_err("exists");
        let msg = format!("{err:#}");
        assert!(msg.contains("out.txt") && msg.contains("--force"), "{msg}");
        check_output(&p, "--output", true).expect("forced");
        let missing = dir.path().join("nope").join("out.txt");
        let msg = format!(
            "{:#}",
            check_output(&missing, "--output", true).expect_err("no dir")
        );
        assert!(msg.contains("does not exist"), "{msg}");
        assert!(
            !dir.path().join("nope").exists(),
            "the folder is never created"
        );
    }

    #[test]
    fn an_uncommitted_output_leaves_nothing_and_a_committed_one_replaces() {
        use std::io::Write;
        let dir = tempfile::tempdir().expect("temp dir");
        let p = dir.path().join("out.txt");
        std::fs::write(&p, b"old").expect("write");
        {
            let (_out, mut f) = AtomicOutput::create(&p, "--output", true).expect("create");
            f.write_all(b"partial").expect("write");
        }
        assert_eq!(std::fs::read(&p).expect("read"), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).expect("ls").count(), 1);
        let (out, mut f) = AtomicOutput::create(&p, "--output", true).expect("create");
        f.write_all(b"new").expect("write");
        drop(f);
        out.commit().expect("commit");
        assert_eq!(std::fs::read(&p).expect("read"), b"new");
        assert_eq!(std::fs::read_dir(dir.path()).expect("ls").count(), 1);
    }
}
