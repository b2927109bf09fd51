//! The firmware's boot banner: the text line it prints before its first sample, and what it
//! says about the robot, checked against the robot config so that a config for another robot
//! or firmware is an error rather than a silently wrong estimate.
//!
//! The simulator prints `boot: wire v1, 1000 Hz, cpr 1024/1024` (left/right encoder counts per
//! wheel revolution); the MBED firmware prints `boot: cpe firmware, wire format CPE1 v1,
//! 1000 Hz, 921600 baud, built …` (the rate, no counts). Pure: no I/O.

use crate::config::RobotConfig;

/// What a boot banner says (each item when it says it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Banner {
    /// The sample rate, Hz (`1000 Hz`).
    pub rate_hz: Option<u32>,
    /// Encoder counts per wheel revolution, left and right (`cpr 1024/1024`).
    pub cpr: Option<(u32, u32)>,
}

impl Banner {
    /// Parse a firmware text line: `Some` for a boot banner (a line starting with `boot:`),
    /// whatever it says; `None` for any other line.
    pub fn parse(line: &str) -> Option<Self> {
        let rest = line.trim().strip_prefix("boot:")?;
        let mut banner = Self::default();
        for part in rest.split(',') {
            let words: Vec<&str> = part.split_whitespace().collect();
            match words.as_slice() {
                [n, unit] if unit.eq_ignore_ascii_case("hz") => {
                    banner.rate_hz = n.parse().ok();
                }
                ["cpr", v] => {
                    banner.cpr = v
                        .split_once('/')
                        .and_then(|(l, r)| Some((l.parse().ok()?, r.parse().ok()?)));
                }
                _ => {}
            }
        }
        Some(banner)
    }

    /// Compare with `cfg`: `Err` says what the banner and the config each say, for every item
    /// the config also has (counts per revolution; the config carries no sample rate).
    pub fn check(&self, cfg: &RobotConfig) -> Result<(), String> {
        if let Some((l, r)) = self.cpr {
            let (cl, cr) = (cfg.left.counts_per_rev, cfg.right.counts_per_rev);
            if (l, r) != (cl, cr) {
                return Err(format!(
                    "the firmware's boot banner says cpr {l}/{r} (left/right encoder counts per \
                     revolution) but the config says left.counts_per_rev = {cl}, \
                     right.counts_per_rev = {cr}: the config is for another robot or firmware"
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_simulator_and_firmware_banners_parse() {
        assert_eq!(
            Banner::parse("boot: wire v1, 1000 Hz, cpr 1024/2048"),
            Some(Banner {
                rate_hz: Some(1000),
                cpr: Some((1024, 2048))
            })
        );
        assert_eq!(
            Banner::parse(
                "boot: cpe firmware, wire format CPE1 v1, 500 Hz, 921600 baud, built Jan 1 2026"
            ),
            Some(Banner {
                rate_hz: Some(500),
                cpr: None
            })
        );
        assert_eq!(Banner::parse("MBED CPE firmware 1.4.2 boot"), None);
        assert_eq!(Banner::parse("dbg: seq=3 vbat=24.1V"), None);
        assert_eq!(
            Banner::parse("boot: cpr x/1"),
            Some(Banner::default()),
            "a garbled value is not a claim"
        );
    }

    #[test]
    fn a_count_mismatch_names_both_sides() {
        let cfg = RobotConfig::reference();
        let cpr = cfg.left.counts_per_rev;
        let same = Banner {
            rate_hz: Some(1000),
            cpr: Some((cpr, cfg.right.counts_per_rev)),
        };
        assert_eq!(same.check(&cfg), Ok(()));
        let other = Banner {
            cpr: Some((cpr / 4, cfg.right.counts_per_rev)),
            ..same
        };
        let err = other.check(&cfg).expect_err("mismatch");
        assert!(
            err.contains(&format!("cpr {}/", cpr / 4))
                && err.contains(&format!("left.counts_per_rev = {cpr}")),
            "{err}"
        );
        assert_eq!(Banner::default().check(&cfg), Ok(()), "nothing said");
    }
}
