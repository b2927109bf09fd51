//! The project's binaries as child processes of a test: found next to the test executable,
//! their stderr (and stdout) kept in files, killed when dropped.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The path of the workspace binary `name` (`cpe-bridge`, …) of this build profile.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test's path");
    let dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("target/release/deps");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} not built: run `cargo build --release --workspace --tests` first",
        path.display()
    );
    path
}

/// A child process whose stderr and stdout go to files; SIGKILLed when dropped.
pub struct Child {
    child: std::process::Child,
    stderr: PathBuf,
    stdout: PathBuf,
}

impl Child {
    /// Start `program args` with `RUST_LOG=info`, stderr to `stderr`, stdout discarded.
    pub fn spawn(program: &Path, args: &[&str], stderr: PathBuf) -> Self {
        let mut cmd = Command::new(program);
        cmd.args(args);
        Self::start(cmd, stderr, None)
    }

    /// Start `cmd` (its program and arguments set) with `RUST_LOG=info`, stderr to `stderr`,
    /// stdout to `stdout` if given (else discarded).
    pub fn start(mut cmd: Command, stderr: PathBuf, stdout: Option<PathBuf>) -> Self {
        let err = std::fs::File::create(&stderr).expect("stderr file");
        let out = match &stdout {
            Some(path) => Stdio::from(std::fs::File::create(path).expect("stdout file")),
            None => Stdio::null(),
        };
        let child = cmd
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {cmd:?}: {e}"));
        Self {
            child,
            stderr,
            stdout: stdout.unwrap_or_default(),
        }
    }

    /// The process id.
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// SIGKILL, as the OOM killer or a power cut would.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Send `signal` (`INT`, `TERM`, …) with `kill`; whether `kill` succeeded.
    pub fn signal(&self, signal: &str) -> bool {
        Command::new("kill")
            .args([format!("-{signal}"), self.child.id().to_string()])
            .status()
            .is_ok_and(|s| s.success())
    }

    /// The exit status, if it has exited.
    pub fn try_status(&mut self) -> Option<ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// SIGINT (Ctrl-C), then wait up to `timeout` for the exit; SIGKILL after that (`None`).
    pub fn interrupt(&mut self, timeout: Duration) -> Option<ExitStatus> {
        if let Some(status) = self.try_status() {
            return Some(status);
        }
        self.signal("INT");
        self.wait(timeout).or_else(|| {
            self.kill();
            None
        })
    }

    /// Wait up to `timeout` for the exit.
    pub fn wait(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.try_status() {
                return Some(status);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Whether it still runs.
    pub fn is_running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// The TCP endpoint its Zenoh session listens on, as it reports it in its log (every
    /// session logs `zenoh session open` with `listening=[…]` at INFO): what a test gives its
    /// own sessions to connect to when the child listens on `tcp/127.0.0.1:0`. Panics if the
    /// child exits first or says nothing within `timeout`.
    pub fn wait_endpoint(&mut self, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(all) = cpe_runtime::testing::reported_endpoints(&self.stderr()) {
                return all
                    .iter()
                    .find(|e| e.starts_with("tcp/"))
                    .cloned()
                    .unwrap_or_else(|| panic!("the child listens on no tcp endpoint: {all:?}"));
            }
            assert!(
                self.is_running(),
                "the child exited before its session opened: {}",
                self.stderr()
            );
            assert!(
                Instant::now() < deadline,
                "the child reported no endpoint within {timeout:?}: {}",
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Wait until its stderr contains `text`; panics, naming `what`, if it exits first or says
    /// nothing of the kind within `timeout`.
    pub fn wait_stderr(&mut self, text: &str, timeout: Duration, what: &str) {
        let deadline = Instant::now() + timeout;
        while !self.stderr().contains(text) {
            assert!(
                self.is_running(),
                "{what} exited before saying {text:?}: {}",
                self.stderr()
            );
            assert!(
                Instant::now() < deadline,
                "{what} did not say {text:?} within {timeout:?}: {}",
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// What it wrote to stderr so far.
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// What it wrote to stdout so far (empty if stdout was discarded).
    pub fn stdout(&self) -> String {
        std::fs::read_to_string(&self.stdout).unwrap_or_default()
    }
}

impl Drop for Child {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Resident memory (`VmRSS`) of process `pid`, kB; `None` if it cannot be read.
pub fn rss_kb(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}
