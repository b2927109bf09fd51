//! The emulated firmware takes commands: `firmware/qemu/check.sh` builds the C core for the
//! Cortex-M3, runs it in QEMU (`lm3s6965evb`), and `firmware/qemu/check_commands.py` writes
//! good and bad `$CMD1`/`$STOP` lines to its UART's pseudo-terminal and checks each answer (a
//! `cpe-fw:` line: taken, or refused and why) and its own watchdog stop.

use std::process::Command;

use cpe_tests::env::require;
use cpe_tests::net::workspace_root;

#[test]
fn the_emulated_firmware_takes_good_commands_refuses_bad_ones_and_times_out() {
    if !require(
        &["arm-none-eabi-gcc", "qemu-system-arm", "python3"],
        "gcc-arm-none-eabi qemu-system-arm python3",
    ) {
        return;
    }
    let script = workspace_root().join("firmware/qemu/check.sh");
    let out = Command::new("bash")
        .arg(&script)
        .output()
        .expect("run check.sh");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "check.sh failed:\n{text}");
    assert!(text.contains("check: OK"), "{text}");
    assert!(!text.contains("SKIPPED"), "{text}");
}
