//! One INFO line when a contact starts and one when it ends, with its position and force.
//!
//! The core reports every sample; people reading a log want the events. [`ContactLog`] watches
//! the stream of [`ContactMsg`]s of one robot and logs the transitions: the start (time, force,
//! the first position) and the end (duration, the last position with its standard error, the
//! mean force over the contact).

use cpe_protocol::msg::ContactMsg;
use cpe_protocol::RobotId;

/// Watches one robot's contact estimates for starts and ends.
#[derive(Debug)]
pub struct ContactLog {
    robot: RobotId,
    open: Option<Open>,
}

#[derive(Debug, Clone, Copy)]
struct Open {
    start_t_s: f64,
    force_sum_n: f64,
    samples: u64,
    last: ContactMsg,
}

/// A contact that just ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ended {
    /// When it started, MBED s.
    pub start_t_s: f64,
    /// How long it lasted, s.
    pub duration_s: f64,
    /// The last position estimate, m from the left wheel.
    pub from_left_m: Option<f64>,
    /// Its standard error, m.
    pub std_m: Option<f64>,
    /// The mean force over the contact, N.
    pub mean_force_n: f64,
}

impl ContactLog {
    /// Nothing seen yet.
    pub fn new(robot: RobotId) -> Self {
        Self { robot, open: None }
    }

    /// Observe the next estimate; logs and returns the contact that ended with it, if any.
    pub fn observe(&mut self, c: &ContactMsg) -> Option<Ended> {
        match (&mut self.open, c.in_contact) {
            (None, false) => None,
            (None, true) => {
                tracing::info!(
                    robot = %self.robot,
                    t_s = c.t_s,
                    force_n = round3(c.force_n),
                    from_left_m = c.from_left_m.map(round4),
                    "contact started"
                );
                self.open = Some(Open {
                    start_t_s: c.t_s,
                    force_sum_n: c.force_n,
                    samples: 1,
                    last: *c,
                });
                None
            }
            (Some(open), true) => {
                open.force_sum_n += c.force_n;
                open.samples += 1;
                open.last = *c;
                None
            }
            (Some(open), false) => {
                let ended = Ended {
                    start_t_s: open.start_t_s,
                    duration_s: open.last.t_s - open.start_t_s,
                    from_left_m: open.last.from_left_m,
                    std_m: open.last.std_m,
                    mean_force_n: open.force_sum_n / open.samples as f64,
                };
                self.open = None;
                tracing::info!(
                    robot = %self.robot,
                    t_s = c.t_s,
                    duration_s = round3(ended.duration_s),
                    from_left_m = ended.from_left_m.map(round4),
                    std_m = ended.std_m.map(round4),
                    mean_force_n = round3(ended.mean_force_n),
                    "contact ended"
                );
                Some(ended)
            }
        }
    }
}

fn round3(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}

fn round4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

#[cfg(test)]
mod tests {
    use super::*;

    fn contact(t_s: f64, in_contact: bool, force_n: f64, x: f64) -> ContactMsg {
        ContactMsg {
            t_s,
            in_contact,
            force_n,
            from_left_m: in_contact.then_some(x),
            std_m: in_contact.then_some(0.001),
            ..ContactMsg::default()
        }
    }

    #[test]
    fn reports_the_end_with_the_last_position_and_the_mean_force() {
        let mut log = ContactLog::new(RobotId::new("r1").expect("id"));
        assert_eq!(log.observe(&contact(0.0, false, 0.1, 0.0)), None);
        assert_eq!(log.observe(&contact(1.0, true, 10.0, 0.30)), None);
        assert_eq!(log.observe(&contact(1.5, true, 14.0, 0.21)), None);
        let ended = log.observe(&contact(2.0, false, 0.2, 0.0)).expect("ended");
        assert_eq!(ended.from_left_m, Some(0.21));
        assert!((ended.mean_force_n - 12.0).abs() < 1e-12);
        assert!((ended.duration_s - 0.5).abs() < 1e-12);
        assert_eq!(log.observe(&contact(2.1, false, 0.0, 0.0)), None);
    }
}
