//! What the machine has: tools a test needs, and whether the test may skip without them.
//!
//! The test command (`tests/run.sh`) installs every system package the tests use when it runs
//! as root (`tests/setup.sh`), so there a missing tool is a failure that names the package.
//! Only where the machine truly cannot install it (not root) does a test skip, and it says so.

use std::process::Command;

/// Whether this process runs as root (CI does).
pub fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// Whether `program` is on the PATH.
pub fn has(program: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {program}")])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// `true` if every program is there. Otherwise: as root, panic naming the Debian package to
/// install (`apt_package`); not as root, print why the test is skipped and return `false`.
pub fn require(programs: &[&str], apt_package: &str) -> bool {
    let missing: Vec<&str> = programs.iter().copied().filter(|p| !has(p)).collect();
    if missing.is_empty() {
        return true;
    }
    assert!(
        !is_root(),
        "{missing:?} not found: install them with `apt-get install -y {apt_package}` \
         (tests/setup.sh does)"
    );
    eprintln!(
        "SKIPPED: {missing:?} not found and this is not root, so `apt-get install -y \
         {apt_package}` cannot be run here"
    );
    false
}

/// Whether `python` has the zenoh client. Where it does not, a test skips with a message when
/// this is not root, and fails as root (tests/setup.sh installs it).
pub fn python_zenoh(python: &str) -> bool {
    let ok = Command::new(python)
        .args(["-c", "import zenoh"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            !is_root(),
            "the Python zenoh client is missing: pip install -r tests/python/requirements.txt \
             (tests/setup.sh does)"
        );
        eprintln!("SKIPPED: the Python zenoh client is missing and this is not root");
    }
    ok
}
