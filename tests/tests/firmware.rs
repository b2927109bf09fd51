//! The reference firmware (`firmware/`), as close to hardware as this machine gets.
//!
//! * `the_c_core_cross_compiles_for_cortex_m3`: `firmware/check-arm.sh` builds `cpe_wire.c` with
//!   Debian's `arm-none-eabi-gcc -mcpu=cortex-m3 -mthumb`, warnings as errors.
//! * `the_bridge_reads_emulated_firmware`: the C core runs bare-metal on QEMU's `lm3s6965evb`
//!   (a Cortex-M3) and writes its 1 kHz `$CPE1` stream to UART0, which QEMU puts on a
//!   pseudo-terminal; the real serial bridge (`cpe_bridge::serial::run`) reads that pty like
//!   `/dev/ttyACM0`. Every line must decode, seq must count up by one across its wrap, and the
//!   counters must wrap as the emulated firmware makes them.
//!
//! The byte-for-byte agreement of the C and Rust encoders is `cpe-firmware`'s property test.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use cpe_bridge::serial::SerialOptions;
use cpe_protocol::keys;
use cpe_protocol::msg::RawMsg;
use cpe_tests::env::require;
use cpe_tests::net::{open_listener, open_peer, robot, wait_for, workspace_root};
use tokio_util::sync::CancellationToken;

#[test]
fn the_c_core_cross_compiles_for_cortex_m3() {
    if !require(
        &["arm-none-eabi-gcc", "arm-none-eabi-size"],
        "gcc-arm-none-eabi",
    ) {
        return;
    }
    let script = workspace_root().join("firmware/check-arm.sh");
    let out = Command::new("bash")
        .arg(&script)
        .output()
        .expect("run check-arm.sh");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "check-arm.sh failed:\n{text}");
    assert!(text.contains("check-arm: OK"), "{text}");
    assert!(!text.contains("SKIPPED"), "{text}");
}

/// QEMU, killed (with its pty) when dropped, also on a panic.
struct Qemu(Child);

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Build the emulated firmware into `dir` and start it; returns QEMU and its UART's pty.
fn start_qemu(dir: &std::path::Path) -> (Qemu, PathBuf) {
    let build = Command::new("bash")
        .arg(workspace_root().join("firmware/qemu/build.sh"))
        .arg(dir)
        .output()
        .expect("run firmware/qemu/build.sh");
    assert!(
        build.status.success(),
        "the emulated firmware does not build:\n{}",
        String::from_utf8_lossy(&build.stderr)
    );
    let mut child = Command::new("qemu-system-arm")
        .args(["-M", "lm3s6965evb", "-display", "none", "-monitor", "none"])
        .args(["-serial", "pty", "-kernel"])
        .arg(dir.join("cpe-qemu.elf"))
        // The guest clock follows executed instructions: ticks are not lost on a busy host.
        .args(["-icount", "shift=auto"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start qemu-system-arm");
    let stdout = child.stdout.take().expect("qemu stdout");
    let qemu = Qemu(child);
    // QEMU says "char device redirected to /dev/pts/N (label serial0)" on stdout.
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(rest) = line.split("redirected to ").nth(1) {
                let path = rest.split_whitespace().next().unwrap_or("").to_owned();
                let _ = tx.send(path);
            }
        }
    });
    let pty = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("qemu names its pty within 30 s");
    (qemu, PathBuf::from(pty))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_bridge_reads_emulated_firmware() {
    if !require(
        &["arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-system-arm"],
        "gcc-arm-none-eabi qemu-system-arm",
    ) {
        return;
    }
    let tmp = tempfile::tempdir().expect("temp dir");
    let (qemu, pty) = start_qemu(tmp.path());

    let (bridge_session, port) = open_listener().await;
    let test_session = open_peer(&[port]).await;
    let id = robot("rqemu");
    let raw: Arc<Mutex<Vec<RawMsg>>> = Arc::default();
    let _sub = {
        let raw = Arc::clone(&raw);
        test_session
            .declare_subscriber(keys::raw(&id))
            .callback(move |s| {
                if let Ok(m) = cpe_protocol::decode::raw(&s.payload().to_bytes()) {
                    raw.lock().expect("raw").push(m);
                }
            })
            .await
            .expect("raw subscriber")
    };
    cpe_runtime::publish::wait_declarations_reach(
        &test_session,
        &bridge_session,
        Duration::from_secs(10),
    )
    .await
    .expect("the sessions connect");
    let cancel = CancellationToken::new();
    let bridge = tokio::spawn(cpe_bridge::serial::run(
        bridge_session.clone(),
        SerialOptions::new(&pty, cpe_bridge::serial::DEFAULT_BAUD, id.clone()),
        cancel.clone(),
    ));
    // The emulated firmware wraps seq after 3000 samples and t_us after 2500: 4500 samples see
    // both wraps. At 1 kHz that is 4.5 s; a loaded host may run the guest slower.
    let want = 4500;
    let got = wait_for(Duration::from_secs(120), || {
        (raw.lock().expect("raw").len() >= want).then_some(())
    })
    .await;
    cancel.cancel();
    let stats = tokio::time::timeout(Duration::from_secs(10), bridge)
        .await
        .expect("the bridge stops")
        .expect("join")
        .expect("the bridge ran");
    drop(qemu);
    let raw = raw.lock().expect("raw").clone();
    assert!(got.is_some(), "only {} samples in 120 s", raw.len());

    assert_eq!(
        stats.bad_lines, 0,
        "every line the firmware wrote decodes: {stats:?}"
    );
    assert_eq!(stats.lost, 0, "no seq gap: {stats:?}");
    assert!(
        stats.text_lines >= 1,
        "its status lines are firmware text: {stats:?}"
    );
    for w in raw.windows(2) {
        assert_eq!(
            w[1].sample.seq,
            w[0].sample.seq.wrapping_add(1),
            "seq counts up by one"
        );
        assert_eq!(
            w[1].sample.t_us.wrapping_sub(w[0].sample.t_us),
            1000,
            "1 ms between samples on the MBED clock"
        );
        let step = w[1]
            .sample
            .enc_l
            .wrapping_sub(w[0].sample.enc_l)
            .unsigned_abs();
        assert!(
            step <= 7,
            "the left encoder moves 7 counts a sample at most: {step}"
        );
    }
    let wrapped = |f: fn(&RawMsg) -> u32| raw.windows(2).any(|w| f(&w[1]) < f(&w[0]));
    assert!(wrapped(|m| m.sample.seq), "seq wrapped");
    assert!(wrapped(|m| m.sample.t_us), "t_us wrapped");
    assert!(
        raw.windows(2)
            .any(|w| (w[0].sample.enc_l > 0) != (w[1].sample.enc_l > 0)
                && w[0].sample.enc_l.unsigned_abs() > 1 << 30),
        "the left encoder wrapped through i32::MAX"
    );
    let _ = bridge_session.close().await;
    let _ = test_session.close().await;
}
