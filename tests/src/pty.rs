//! Helpers for the tests that feed a bridge through a pseudo-terminal (the MBED's USB port).

use cpe_protocol::wire::Sample;
use serialport::TTYPort;

/// Write everything into the pty's master, waiting while the pty is full (the master's poll
/// times out then).
pub fn write_all(master: &mut TTYPort, mut bytes: &[u8]) {
    use std::io::Write;
    while !bytes.is_empty() {
        match master.write(bytes) {
            Ok(n) => bytes = &bytes[n..],
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => panic!("pty write: {e}"),
        }
    }
}

/// A valid sample number `i` of a synthetic stream: seq `i`, 1 ms apart, moving encoders.
pub fn sample(i: u32) -> Sample {
    Sample {
        seq: i,
        t_us: i.wrapping_mul(1000),
        enc_l: i as i32 * 3,
        enc_r: -(i as i32),
        i_l_ma: (i % 700) as i32 - 350,
        i_r_ma: 120,
        iref_l_ma: 100,
        iref_r_ma: -100,
    }
}
