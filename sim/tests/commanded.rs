//! A commanded scenario obeys `$CMD1` and `$STOP` through the firmware's speed loop: the true
//! robot reaches the commanded twist, the firmware's own watchdog stops it when the commands
//! stop, and a scripted scenario refuses commands.

use cpe_protocol::command::wheel_speeds_rad_s;
use cpe_protocol::downlink::{Command, WheelSpeeds};
use cpe_sim::{CommandError, SimOutput, Simulator};

/// The `$CMD1` of the twist (v, ω) on the reference robot (W 0.375 m, r 0.05 m).
fn wheels(seq: u32, v_m_s: f64, omega_rad_s: f64) -> Command {
    let (wl, wr) = wheel_speeds_rad_s(v_m_s, omega_rad_s, 0.375, 0.05);
    Command::Wheels(WheelSpeeds {
        seq,
        wl_mrad_s: (wl * 1000.0).round() as i32,
        wr_mrad_s: (wr * 1000.0).round() as i32,
    })
}

/// Run `seconds`, sending `cmd(seq)` every 20 ms while `commanding(t_s)`; the outputs.
fn drive(
    sim: &mut Simulator,
    seconds: f64,
    mut cmd: impl FnMut(u32, f64) -> Option<Command>,
) -> Vec<SimOutput> {
    let mut out = Vec::new();
    let mut seq = 0u32;
    for period in 0..(seconds * 1000.0) as u64 {
        let o = sim.next_sample().expect("a commanded scenario never ends");
        if period % 20 == 0 {
            if let Some(c) = cmd(seq + 1, o.truth.t_s) {
                seq += 1;
                sim.command(&c)
                    .expect("a command within the limits is taken");
            }
        }
        out.push(o);
    }
    out
}

fn mean(out: &[SimOutput], from_s: f64, to_s: f64, f: impl Fn(&SimOutput) -> f64) -> f64 {
    let xs: Vec<f64> = out
        .iter()
        .filter(|o| (from_s..to_s).contains(&o.truth.t_s))
        .map(f)
        .collect();
    assert!(!xs.is_empty());
    xs.iter().sum::<f64>() / xs.len() as f64
}

#[test]
fn a_commanded_twist_is_reached_within_5_percent_in_steady_state() {
    for (v, w) in [(0.3, 0.0), (0.2, 0.8), (-0.15, -0.5)] {
        let mut sim = Simulator::new("commanded", 1).expect("scenario");
        let out = drive(&mut sim, 6.0, |seq, _| Some(wheels(seq, v, w)));
        // At rest before the first command takes effect, then the twist.
        let v_ss = mean(&out, 4.0, 6.0, |o| o.detail.v_m_s);
        let w_ss = mean(&out, 4.0, 6.0, |o| o.detail.omega_rad_s);
        assert!(
            (v_ss - v).abs() <= 0.05 * v.abs().max(0.05),
            "v: commanded {v}, steady {v_ss}"
        );
        assert!(
            (w_ss - w).abs() <= 0.05 * w.abs().max(0.1),
            "ω: commanded {w}, steady {w_ss}"
        );
    }
}

#[test]
fn without_commands_the_robot_stands_still_and_the_firmware_watchdog_stops_it() {
    let mut sim = Simulator::new("commanded", 2).expect("scenario");
    // Standing still: no command at all for 1 s.
    let idle = drive(&mut sim, 1.0, |_, _| None);
    let moved = idle
        .iter()
        .map(|o| o.truth.x_m.hypot(o.truth.y_m))
        .fold(0.0, f64::max);
    assert!(moved < 1e-4, "moved {moved} m without a command");
    // Driving until t = 3 s, then silence: the firmware's own 0.5 s timeout stops the wheels.
    let out = drive(&mut sim, 5.0, |seq, t| {
        (t < 3.0).then(|| wheels(seq, 0.3, 0.0))
    });
    let at = |t: f64| {
        out.iter()
            .find(|o| o.truth.t_s >= t)
            .map(|o| o.detail.v_m_s)
            .expect("sample")
    };
    assert!(
        at(3.4) > 0.25,
        "still driving before the timeout: {}",
        at(3.4)
    );
    assert!(
        at(4.2).abs() < 0.01,
        "stopped after the timeout: {}",
        at(4.2)
    );
    let text: String = out
        .iter()
        .map(|o| String::from_utf8_lossy(&o.wire).into_owned())
        .collect();
    assert!(
        text.contains("cpe-fw: watchdog"),
        "the firmware says why it stopped"
    );
}

#[test]
fn stop_ramps_down_and_a_scripted_scenario_refuses_commands() {
    let mut sim = Simulator::new("commanded", 3).expect("scenario");
    let out = drive(&mut sim, 4.0, |seq, t| {
        Some(if t < 2.5 {
            wheels(seq, 0.3, 0.0)
        } else {
            Command::Stop
        })
    });
    let last = out.last().expect("samples");
    assert!(
        last.detail.v_m_s.abs() < 0.01,
        "stopped: {}",
        last.detail.v_m_s
    );
    // Over the firmware's own limit (20 rad/s): refused, whatever the bridge let through.
    let over = Command::Wheels(WheelSpeeds {
        seq: 1000,
        wl_mrad_s: 25_000,
        wr_mrad_s: 0,
    });
    assert!(matches!(sim.command(&over), Err(CommandError::Refused(_))));

    let mut scripted = Simulator::new("straight_center", 1).expect("scenario");
    scripted.next_sample();
    assert_eq!(
        scripted.command(&wheels(1, 0.1, 0.0)),
        Err(CommandError::Scripted)
    );
}
