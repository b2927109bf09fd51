//! A serial cable made of two pseudo-terminals: the simulated MBED opens one end by path, the
//! bridge the other, exactly as they would `/dev/ttyACM0`, and two relay threads copy the
//! bytes both ways (the samples up, the `$CMD1`/`$STOP` lines down).
//!
//! A pty pair alone will not do: its master has no path, and the simulator and the bridge both
//! open a path. So the cable is two pairs whose masters the relays join.

use std::io::{Read, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use cpe_runtime::io::is_transient;
use serialport::SerialPort as _;

/// The two ends of the cable, and its relays.
pub struct Link {
    /// The end the simulated MBED opens.
    pub sim_path: PathBuf,
    /// The end the bridge opens.
    pub bridge_path: PathBuf,
    stop: Arc<AtomicBool>,
    relays: Vec<std::thread::JoinHandle<u64>>,
    /// The slaves are kept open here so that a reopen by either side finds its end.
    _slaves: (serialport::TTYPort, serialport::TTYPort),
}

impl Link {
    /// Two pty pairs, their masters joined both ways.
    pub fn open() -> anyhow::Result<Self> {
        let (master_a, slave_a) =
            serialport::TTYPort::pair().context("cannot create pseudo-terminal A")?;
        let (master_b, slave_b) =
            serialport::TTYPort::pair().context("cannot create pseudo-terminal B")?;
        let sim_path = PathBuf::from(slave_a.name().context("pty A has no path")?);
        let bridge_path = PathBuf::from(slave_b.name().context("pty B has no path")?);
        let stop = Arc::new(AtomicBool::new(false));
        let up = (
            master_a
                .try_clone_native()
                .context("cannot clone pty A's master")?,
            master_b
                .try_clone_native()
                .context("cannot clone pty B's master")?,
        );
        let mut relays = Vec::new();
        for (name, from, to) in [
            ("cpe-pty-up", up.0, up.1),
            ("cpe-pty-down", master_b, master_a),
        ] {
            let stop = Arc::clone(&stop);
            relays.push(
                std::thread::Builder::new()
                    .name(name.into())
                    .spawn(move || relay(from, to, &stop))
                    .context("cannot start a pty relay")?,
            );
        }
        tracing::info!(sim_end = %sim_path.display(), bridge_end = %bridge_path.display(), "pseudo-terminal cable ready");
        Ok(Self {
            sim_path,
            bridge_path,
            stop,
            relays,
            _slaves: (slave_a, slave_b),
        })
    }

    /// Stop the relays and close the cable.
    pub fn close(self) {
        self.stop.store(true, Ordering::Relaxed);
        for r in self.relays {
            let _ = r.join();
        }
    }
}

/// Copy `from` to `to` until `stop`; the bytes copied. Bytes that the far end does not take
/// within 20 ms are dropped, as a UART drops what nobody reads: a process that dies at one end
/// never stalls the other.
fn relay(mut from: serialport::TTYPort, mut to: serialport::TTYPort, stop: &AtomicBool) -> u64 {
    // Short reads, so that `stop` is seen soon.
    let _ = from.set_timeout(Duration::from_millis(50));
    let _ = to.set_timeout(Duration::from_millis(20));
    let mut buf = [0u8; 4096];
    let mut total = 0u64;
    let mut dropping = false;
    while !stop.load(Ordering::Relaxed) {
        match from.read(&mut buf) {
            Ok(0) => std::thread::sleep(Duration::from_millis(5)),
            Ok(n) => match to.write_all(&buf[..n]) {
                Ok(()) => {
                    total += n as u64;
                    dropping = false;
                }
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                    if !dropping {
                        tracing::debug!("pty relay: the far end reads nothing; dropping bytes");
                        dropping = true;
                    }
                }
                Err(err) => {
                    tracing::warn!(cause = %err, "pty relay write failed");
                    std::thread::sleep(Duration::from_millis(5));
                }
            },
            Err(e) if is_transient(&e) => {}
            Err(e) => {
                tracing::warn!(cause = %e, "pty relay read failed");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
    total
}
