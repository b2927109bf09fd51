//! Two-host tests in Linux network namespaces: a "robot" and a "lab" joined by a veth pair, whose
//! robot → lab direction can be slowed ([`TwoHosts::congest`]) or cut ([`TwoHosts::cut`]).
//!
//! Everything goes through the `ip` and `tc` programs (iproute2); nothing here enters a namespace
//! in-process. A test runs its programs on either host with [`TwoHosts::command`] and skips,
//! saying why, when [`TwoHosts::create`] returns `None` (not root, no `ip`, no `CAP_SYS_ADMIN`).
//!
//! What was checked by hand on the CI kernel (iproute2 6.1, no `netem`; `tbf` and `htb` exist):
//! * the veth ends are created straight inside their namespaces, so their names never collide
//!   with another pair's (or the host's), and the 10.x subnets live only inside the two
//!   namespaces; names are unique per run anyway, for readable logs;
//! * an interface name longer than 15 bytes fails with "Attribute failed policy validation";
//! * a veth end's default root qdisc is `noqueue`, and deleting it fails with "Cannot delete
//!   qdisc with handle of zero" ([`TwoHosts::uncongest`] accepts that);
//! * a `tbf` root qdisc survives [`TwoHosts::cut`] and [`TwoHosts::restore`];
//! * while cut, the robot's sends fail at once ("Network is unreachable": its connected route
//!   goes with the link) and the lab's time out; the address and route come back with the link,
//!   and an established TCP connection survives a cut of a second or two.

use std::ffi::OsStr;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Once;
use std::thread;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use crate::env::{has, is_root};

/// Pairs created by this process so far: makes names and subnets unique within a run.
static COUNTER: AtomicU32 = AtomicU32::new(0);

/// Prefix of the robot namespaces' names (`cpe-robot-<pid>-<n>`).
const ROBOT_NS_PREFIX: &str = "cpe-robot-";
/// Prefix of the lab namespaces' names (`cpe-lab-<pid>-<n>`).
const LAB_NS_PREFIX: &str = "cpe-lab-";
/// Prefix of the one-host namespaces' names (`cpe-host-<pid>-<n>`, [`OneHost`]).
const HOST_NS_PREFIX: &str = "cpe-host-";

/// One namespace with only `lo`, up: a host of its own, where a test may bind fixed ports
/// (the one-host defaults' `127.0.0.1:7447`) without touching the machine or the tests that run
/// beside it. Dropping it deletes the namespace (kill its children first, as for [`TwoHosts`]).
#[derive(Debug)]
pub struct OneHost {
    /// The namespace's name (`cpe-host-<pid>-<n>`).
    pub name: String,
}

impl OneHost {
    /// Create the namespace and bring `lo` up in it. `None`, with an `eprintln!` saying why the
    /// test is skipped, when not root, without `ip`, or when `ip netns add` fails.
    pub fn create() -> Option<Self> {
        if !is_root() {
            eprintln!("SKIPPED: this test binds fixed ports in a network namespace of its own, which needs root (`ip netns add`), and this is not root");
            return None;
        }
        if !has("ip") {
            eprintln!("SKIPPED: network-namespace test needs `ip` (apt-get install -y iproute2), not found");
            return None;
        }
        static SWEEP: Once = Once::new();
        SWEEP.call_once(delete_stale_namespaces);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let name = format!("{HOST_NS_PREFIX}{}-{n}", std::process::id());
        if let Err(e) = ip_netns("add", &name) {
            eprintln!("SKIPPED: cannot create a network namespace (no CAP_SYS_ADMIN?): {e:#}");
            return None;
        }
        let host = OneHost { name };
        match TwoHosts::run(&host.name, &["ip", "link", "set", "lo", "up"]) {
            Ok(_) => Some(host),
            Err(e) => {
                eprintln!("SKIPPED: cannot bring lo up in {}: {e:#}", host.name);
                None
            }
        }
    }

    /// A `Command` that runs `program` in this namespace.
    pub fn command(&self, program: impl AsRef<OsStr>) -> Command {
        TwoHosts::command(&self.name, program)
    }
}

impl Drop for OneHost {
    fn drop(&mut self) {
        if let Err(e) = ip_netns("del", &self.name) {
            eprintln!("netns: could not delete namespace {}: {e:#}", self.name);
        }
    }
}

/// The statistics of a root qdisc, from its `Sent X bytes Y pkt (dropped Z, …)` line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct QdiscStats {
    /// Bytes the qdisc has passed to the device.
    pub sent_bytes: u64,
    /// Packets the qdisc has passed to the device (GSO packets count once).
    pub sent_packets: u64,
    /// Packets the qdisc has dropped (for `tbf`: those that waited longer than its latency).
    pub dropped: u64,
    /// Times a packet had to wait for tokens (for `tbf`: the link was at its rate).
    pub overlimits: u64,
}

/// Two namespaces "robot" and "lab" joined by a veth pair, with addresses 10.<a>.<b>.1/24
/// (robot) and .2/24 (lab).
///
/// Dropping it deletes both namespaces, which removes the veth pair. A namespace lives on while
/// a process runs in it, so kill and reap the children started with [`TwoHosts::command`] first:
/// declare the `TwoHosts` before them (locals drop in reverse order) or drop them explicitly.
#[derive(Debug)]
pub struct TwoHosts {
    /// Name of the robot's network namespace (`cpe-robot-<pid>-<n>`).
    pub robot: String,
    /// Name of the lab's network namespace (`cpe-lab-<pid>-<n>`).
    pub lab: String,
    /// The robot's end of the veth pair (in [`TwoHosts::robot`]).
    pub robot_if: String,
    /// The lab's end of the veth pair (in [`TwoHosts::lab`]).
    pub lab_if: String,
    /// The robot's address, without prefix length (`10.a.b.1`).
    pub robot_ip: String,
    /// The lab's address, without prefix length (`10.a.b.2`).
    pub lab_ip: String,
    /// The pair's subnet (`10.a.b.0/24`).
    pub subnet: String,
}

impl TwoHosts {
    /// Create the two namespaces and the veth pair between them, bring up `lo` in both and both
    /// veth ends, assign the addresses and check that the robot reaches the lab (with `ping`, or
    /// else with a TCP connect that the lab must refuse; skipped without either).
    ///
    /// `None`, with an `eprintln!` saying exactly why the test is skipped, when not root or
    /// `ip netns add` fails (no `CAP_SYS_ADMIN`, no `ip`). A failure after that removes what was
    /// created and returns `None` with the reason as well.
    ///
    /// Names are unique per run: namespaces `cpe-robot-<pid>-<n>` / `cpe-lab-<pid>-<n>`,
    /// interfaces `cper<pid % 100000, 5 digits><n>` / `cpel…` (at most 15 bytes: the kernel's
    /// limit), subnet `10.(200 + n % 50).(pid % 250).0/24`. The first call in a process also
    /// deletes the `cpe-robot-*` / `cpe-lab-*` namespaces left by processes that no longer exist
    /// (killed before their `Drop` ran).
    pub fn create() -> Option<Self> {
        if !is_root() {
            eprintln!(
                "SKIPPED: network-namespace test needs root (`ip netns add`), and this is not root"
            );
            return None;
        }
        if !has("ip") {
            eprintln!("SKIPPED: network-namespace test needs `ip` (apt-get install -y iproute2), not found");
            return None;
        }
        static SWEEP: Once = Once::new();
        SWEEP.call_once(delete_stale_namespaces);

        let pid = std::process::id();
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let (a, b) = (200 + n % 50, pid % 250);
        let robot = format!("{ROBOT_NS_PREFIX}{pid}-{n}");
        let lab = format!("{LAB_NS_PREFIX}{pid}-{n}");
        let robot_if = format!("cper{:05}{}", pid % 100_000, n % 1_000_000);
        let lab_if = format!("cpel{:05}{}", pid % 100_000, n % 1_000_000);

        if let Err(e) = ip_netns("add", &robot) {
            eprintln!("SKIPPED: cannot create network namespaces (no CAP_SYS_ADMIN?): {e:#}");
            return None;
        }
        if let Err(e) = ip_netns("add", &lab) {
            eprintln!("SKIPPED: cannot create a second network namespace: {e:#}");
            if let Err(e) = ip_netns("del", &robot) {
                eprintln!("netns: could not delete namespace {robot}: {e:#}");
            }
            return None;
        }
        // From here on, dropping `hosts` deletes both namespaces and with them the veth pair.
        let hosts = TwoHosts {
            robot,
            lab,
            robot_if,
            lab_if,
            robot_ip: format!("10.{a}.{b}.1"),
            lab_ip: format!("10.{a}.{b}.2"),
            subnet: format!("10.{a}.{b}.0/24"),
        };
        match hosts.set_up() {
            Ok(()) => Some(hosts),
            Err(e) => {
                eprintln!(
                    "SKIPPED: network namespaces {} and {} created, but setting them up failed \
                     (deleting them): {e:#}",
                    hosts.robot, hosts.lab
                );
                None
            }
        }
    }

    /// The veth pair, `lo`, the addresses and the reachability check of [`TwoHosts::create`].
    fn set_up(&self) -> Result<()> {
        let out = ip(&[
            "link",
            "add",
            &self.robot_if,
            "netns",
            &self.robot,
            "type",
            "veth",
            "peer",
            "name",
            &self.lab_if,
            "netns",
            &self.lab,
        ])?;
        check(&out, "ip link add … type veth")?;
        for (ns, dev, host) in [
            (&self.robot, &self.robot_if, &self.robot_ip),
            (&self.lab, &self.lab_if, &self.lab_ip),
        ] {
            Self::run(ns, &["ip", "link", "set", "lo", "up"])?;
            Self::run(
                ns,
                &["ip", "addr", "add", &format!("{host}/24"), "dev", dev],
            )?;
            Self::run(ns, &["ip", "link", "set", dev, "up"])?;
        }
        self.wait_robot_if_up()?;
        self.check_reachable()
    }

    /// Check that the robot reaches the lab: `ping -c1 -W2`, or without `ping` a TCP connect to
    /// the lab's port 9 (nothing listens there in a fresh namespace, so a reachable lab answers
    /// "Connection refused"); no check when neither `ping` nor `bash` and `timeout` exist.
    fn check_reachable(&self) -> Result<()> {
        if has("ping") {
            Self::run(&self.robot, &["ping", "-c1", "-W2", &self.lab_ip])
                .context("the robot cannot ping the lab")?;
            return Ok(());
        }
        if !(has("bash") && has("timeout")) {
            return Ok(());
        }
        let probe = format!("exec 3<>/dev/tcp/{}/9", self.lab_ip);
        let deadline = Instant::now() + Duration::from_secs(3);
        loop {
            let out = exec(&self.robot, &["timeout", "1", "bash", "-c", &probe])?;
            let stderr = String::from_utf8_lossy(&out.stderr);
            if out.status.success() || stderr.contains("Connection refused") {
                return Ok(());
            }
            if Instant::now() >= deadline {
                bail!(
                    "the robot ({}) cannot reach the lab ({}) over TCP: {}",
                    self.robot_ip,
                    self.lab_ip,
                    stderr.trim()
                );
            }
            thread::sleep(Duration::from_millis(100));
        }
    }

    /// Wait (up to 3 s) until the robot's veth end is operationally up (carrier on both ends).
    fn wait_robot_if_up(&self) -> Result<()> {
        let path = format!("/sys/class/net/{}/operstate", self.robot_if);
        let deadline = Instant::now() + Duration::from_secs(3);
        loop {
            let state = Self::run(&self.robot, &["cat", &path])?;
            if state.trim() == "up" {
                return Ok(());
            }
            if Instant::now() >= deadline {
                bail!("{} is still {:?} after 3 s", self.robot_if, state.trim());
            }
            thread::sleep(Duration::from_millis(20));
        }
    }

    /// A `Command` that runs `program` inside namespace `ns` (`ip netns exec <ns> <program>`);
    /// add its arguments with `.arg`/`.args`.
    pub fn command(ns: &str, program: impl AsRef<OsStr>) -> Command {
        let mut command = Command::new("ip");
        command.args(["netns", "exec", ns]).arg(program);
        command
    }

    /// [`TwoHosts::command`] with its arguments.
    pub fn command_with(ns: &str, program: impl AsRef<OsStr>, args: &[&str]) -> Command {
        let mut command = Self::command(ns, program);
        command.args(args);
        command
    }

    /// Run `args` (program first) in namespace `ns` to completion, with stdin closed, and return
    /// its stdout. The error names the command line, its exit status and its stderr.
    pub fn run(ns: &str, args: &[&str]) -> Result<String> {
        let out = exec(ns, args)?;
        check(&out, &format!("ip netns exec {ns} {}", args.join(" ")))?;
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    }

    /// Congest the robot → lab direction: `tc qdisc replace dev <robot_if> root tbf rate
    /// <rate_kbit>kbit burst <burst_bytes> latency <latency_ms>ms` in the robot's namespace.
    ///
    /// Packets that would wait longer than `latency_ms` are dropped; `burst_bytes` must be at
    /// least one full frame (1514 bytes at the default MTU), or `tbf` drops every full-size
    /// packet. Calling it again replaces the previous settings.
    pub fn congest(&self, rate_kbit: u64, burst_bytes: u64, latency_ms: u64) -> Result<()> {
        if rate_kbit == 0 || burst_bytes == 0 {
            bail!("congest: rate ({rate_kbit} kbit) and burst ({burst_bytes} B) must be positive");
        }
        let rate = format!("{rate_kbit}kbit");
        let burst = burst_bytes.to_string();
        let latency = format!("{latency_ms}ms");
        Self::run(
            &self.robot,
            &[
                "tc",
                "qdisc",
                "replace",
                "dev",
                &self.robot_if,
                "root",
                "tbf",
                "rate",
                &rate,
                "burst",
                &burst,
                "latency",
                &latency,
            ],
        )?;
        Ok(())
    }

    /// Remove the robot's root qdisc (`tc qdisc del dev <robot_if> root`), back to the veth's
    /// default `noqueue`. Not being congested is no error; every other failure is.
    pub fn uncongest(&self) -> Result<()> {
        let args = ["tc", "qdisc", "del", "dev", &self.robot_if, "root"];
        let out = exec(&self.robot, &args)?;
        if out.status.success() {
            return Ok(());
        }
        let stderr = String::from_utf8_lossy(&out.stderr);
        // "handle of zero": the default noqueue (iproute2 6.1, seen here); the others: older
        // kernels and iproute2 versions for "there is no root qdisc to delete".
        const NOTHING_TO_DELETE: [&str; 4] = [
            "Cannot delete qdisc with handle of zero",
            "No such file or directory",
            "Invalid handle",
            "Cannot find specified qdisc",
        ];
        if NOTHING_TO_DELETE.iter().any(|s| stderr.contains(s)) {
            return Ok(());
        }
        check(
            &out,
            &format!("ip netns exec {} {}", self.robot, args.join(" ")),
        )
    }

    /// The robot's root qdisc statistics, parsed from `tc -s qdisc show dev <robot_if>` in the
    /// robot's namespace. Without [`TwoHosts::congest`] that is the veth's `noqueue`, which
    /// counts nothing; use [`TwoHosts::robot_tx_bytes`] for what the interface sent.
    pub fn qdisc_stats(&self) -> Result<QdiscStats> {
        let text = Self::run(
            &self.robot,
            &["tc", "-s", "qdisc", "show", "dev", &self.robot_if],
        )?;
        parse_qdisc_stats(&text).with_context(|| {
            format!(
                "no root qdisc `Sent … bytes … pkt (dropped …` line in `tc -s qdisc show dev {}`:\n{text}",
                self.robot_if
            )
        })
    }

    /// Bytes the robot's veth end has transmitted so far (after its qdisc), from
    /// `/sys/class/net/<robot_if>/statistics/tx_bytes` read inside the robot's namespace.
    pub fn robot_tx_bytes(&self) -> Result<u64> {
        let path = format!("/sys/class/net/{}/statistics/tx_bytes", self.robot_if);
        let text = Self::run(&self.robot, &["cat", &path])?;
        text.trim()
            .parse()
            .with_context(|| format!("{path} holds {:?}, not a byte count", text.trim()))
    }

    /// Cut the link: `ip link set <robot_if> down` in the robot's namespace. Both directions
    /// stop: the robot's sends fail at once ("Network is unreachable"), the lab's time out. The
    /// qdisc set by [`TwoHosts::congest`] stays.
    pub fn cut(&self) -> Result<()> {
        Self::run(&self.robot, &["ip", "link", "set", &self.robot_if, "down"])?;
        Ok(())
    }

    /// Undo [`TwoHosts::cut`]: `ip link set <robot_if> up` in the robot's namespace, then wait
    /// (up to 3 s) for the link to be operationally up. The address and its route come back.
    pub fn restore(&self) -> Result<()> {
        Self::run(&self.robot, &["ip", "link", "set", &self.robot_if, "up"])?;
        self.wait_robot_if_up()
    }
}

impl Drop for TwoHosts {
    /// Delete both namespaces (`ip netns del`), which removes the veth pair. Kills nothing: a
    /// process still running in a namespace keeps it (unnamed) until it exits, so drop the
    /// children first. Failures are printed, never panicked on.
    fn drop(&mut self) {
        for ns in [&self.robot, &self.lab] {
            if let Err(e) = ip_netns("del", ns) {
                eprintln!("netns: could not delete namespace {ns}: {e:#}");
            }
        }
    }
}

/// The statistics of the root qdisc in `tc -s qdisc show` output: the first `Sent X bytes Y pkt
/// (dropped Z, …` line after the `qdisc <kind> <handle>: root …` line. `None` without one.
fn parse_qdisc_stats(text: &str) -> Option<QdiscStats> {
    let mut lines = text.lines();
    lines.find(|line| {
        let mut words = line.split_whitespace();
        words.next() == Some("qdisc") && words.nth(2) == Some("root")
    })?;
    for line in lines {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.first() {
            Some(&"qdisc") => return None,
            Some(&"Sent") => {}
            _ => continue,
        }
        if words.get(2) != Some(&"bytes") || words.get(4) != Some(&"pkt") {
            return None;
        }
        let dropped = words.iter().position(|w| *w == "(dropped")?;
        let overlimits = words.iter().position(|w| *w == "overlimits")?;
        return Some(QdiscStats {
            sent_bytes: words.get(1)?.parse().ok()?,
            sent_packets: words.get(3)?.parse().ok()?,
            dropped: words.get(dropped + 1)?.trim_end_matches(',').parse().ok()?,
            overlimits: words.get(overlimits + 1)?.parse().ok()?,
        });
    }
    None
}

/// Run `args` (program first) in namespace `ns` to completion, whatever its exit status.
fn exec(ns: &str, args: &[&str]) -> Result<Output> {
    let Some((program, rest)) = args.split_first() else {
        bail!("no program to run in namespace {ns}");
    };
    TwoHosts::command(ns, program)
        .args(rest)
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("cannot run `ip netns exec {ns} {}`", args.join(" ")))
}

/// Run `ip args` in this process's namespace to completion, whatever its exit status.
fn ip(args: &[&str]) -> Result<Output> {
    Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("cannot run `ip {}`", args.join(" ")))
}

/// `ip netns <verb> <name>`, failing unless it succeeds.
fn ip_netns(verb: &str, name: &str) -> Result<()> {
    let out = ip(&["netns", verb, name])?;
    check(&out, &format!("ip netns {verb} {name}"))
}

/// `Ok` if `out` is a success; otherwise an error naming `command_line`, the status and stderr.
fn check(out: &Output, command_line: &str) -> Result<()> {
    if out.status.success() {
        return Ok(());
    }
    bail!(
        "`{command_line}` failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr).trim()
    )
}

/// Delete the `cpe-robot-<pid>-<n>` / `cpe-lab-<pid>-<n>` namespaces whose process is gone
/// (killed before [`TwoHosts`]'s `Drop` ran). Best effort: failures are printed.
fn delete_stale_namespaces() {
    let Ok(out) = ip(&["netns", "list"]) else {
        return;
    };
    let own = std::process::id();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        // "cpe-robot-123-0 (id: 0)"
        let Some(name) = line.split_whitespace().next() else {
            continue;
        };
        let Some(rest) = name
            .strip_prefix(ROBOT_NS_PREFIX)
            .or_else(|| name.strip_prefix(LAB_NS_PREFIX))
            .or_else(|| name.strip_prefix(HOST_NS_PREFIX))
        else {
            continue;
        };
        let Some(Ok(pid)) = rest.split('-').next().map(str::parse::<u32>) else {
            continue;
        };
        if pid == own || Path::new(&format!("/proc/{pid}")).exists() {
            continue;
        }
        match ip_netns("del", name) {
            Ok(()) => eprintln!("netns: deleted {name}, left by process {pid} (gone)"),
            Err(e) => eprintln!("netns: could not delete stale namespace {name}: {e:#}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `tc -s qdisc show dev <veth>` after `congest(400, 3000, 20)` and a 200 kB TCP transfer,
    /// captured on the CI machine (iproute2 6.1); note the trailing spaces.
    const TBF: &str = "qdisc tbf 8001: root refcnt 3 rate 400Kbit burst 3000b lat 20ms \n Sent 209380 bytes 142 pkt (dropped 204, overlimits 262 requeues 0) \n backlog 0b 0p requeues 0\n";

    /// The veth's default root qdisc, uncongested (or after `uncongest`).
    const NOQUEUE: &str = "qdisc noqueue 0: root refcnt 2 \n Sent 0 bytes 0 pkt (dropped 0, overlimits 0 requeues 0) \n backlog 0b 0p requeues 0\n";

    /// An htb root with a tbf child: the root's line comes first but must be the one chosen.
    const HTB: &str = "qdisc htb 1: root refcnt 3 r2q 10 default 0x10 direct_packets_stat 0 direct_qlen 1000\n Sent 74 bytes 1 pkt (dropped 0, overlimits 0 requeues 0) \n backlog 0b 0p requeues 0\nqdisc tbf 10: parent 1:10 rate 500Kbit burst 3000b lat 30ms \n Sent 74 bytes 1 pkt (dropped 0, overlimits 0 requeues 0) \n backlog 0b 0p requeues 0\n";

    #[test]
    fn parses_tbf_root() {
        assert_eq!(
            parse_qdisc_stats(TBF),
            Some(QdiscStats {
                sent_bytes: 209_380,
                sent_packets: 142,
                dropped: 204,
                overlimits: 262,
            })
        );
    }

    #[test]
    fn parses_default_noqueue() {
        assert_eq!(parse_qdisc_stats(NOQUEUE), Some(QdiscStats::default()));
    }

    #[test]
    fn picks_the_root_of_several() {
        assert_eq!(
            parse_qdisc_stats(HTB),
            Some(QdiscStats {
                sent_bytes: 74,
                sent_packets: 1,
                dropped: 0,
                overlimits: 0,
            })
        );
        // A child listed before the root is skipped.
        let child_first = "qdisc tbf 10: parent 1:10 rate 500Kbit burst 3000b lat 30ms \n Sent 9 bytes 9 pkt (dropped 9, overlimits 0 requeues 0) \n backlog 0b 0p requeues 0\nqdisc htb 1: root refcnt 3 r2q 10 default 0x10 direct_packets_stat 0 direct_qlen 1000\n Sent 74 bytes 1 pkt (dropped 0, overlimits 0 requeues 0) \n backlog 0b 0p requeues 0\n";
        assert_eq!(
            parse_qdisc_stats(child_first).map(|s| s.sent_bytes),
            Some(74)
        );
    }

    #[test]
    fn rejects_what_is_not_a_root_with_stats() {
        assert_eq!(parse_qdisc_stats(""), None);
        // A root without its statistics (`tc qdisc show` without -s).
        assert_eq!(
            parse_qdisc_stats("qdisc noqueue 0: root refcnt 2 \nqdisc tbf 10: parent 1:10 rate 1Mbit\n Sent 1 bytes 1 pkt (dropped 0, overlimits 0 requeues 0)\n"),
            None
        );
        assert_eq!(
            parse_qdisc_stats("qdisc tbf 8001: root refcnt 3 \n Sent many bytes 1 pkt (dropped 0, overlimits 0 requeues 0)\n"),
            None
        );
    }
}
