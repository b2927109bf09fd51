//! Print a scenario's truth and contact detail every N ms: a quick look at what the simulator
//! does (`cargo run --release -p cpe-sim --example trace -- NAME [EVERY_MS] [FROM_S] [TO_S]`).
//!
//! Each line: time, in contact, true from_left (m), force (N), body-frame f_x and f_y (N), v, ω,
//! the box's centre in the body frame and its heading relative to the robot, whether it slides,
//! and each corner's normal/tangential force (`S`: sliding).

use cpe_sim::Simulator;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("straight_paper", String::as_str);
    let every: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let from_s: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0.0);
    let to_s: f64 = args
        .get(4)
        .and_then(|s| s.parse().ok())
        .unwrap_or(f64::INFINITY);
    let mut sim = match Simulator::new(name, 7) {
        Ok(sim) => sim,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let mut k = 0u64;
    while let Some(o) = sim.next_sample() {
        k += 1;
        if !k.is_multiple_of(every.max(1)) || o.truth.t_s < from_s || o.truth.t_s > to_s {
            continue;
        }
        let d = &o.detail;
        let corners: Vec<String> = d
            .object
            .map(|i| {
                sim.plant().objects[i]
                    .corners
                    .iter()
                    .filter(|c| c.active)
                    .map(|c| {
                        let s = if c.sliding { "S" } else { "" };
                        format!("{s}{:.1}/{:.1}", c.normal_n, c.tangential_n)
                    })
                    .collect()
            })
            .unwrap_or_default();
        let centre = d
            .object_centre_body_m
            .map_or_else(|| "-".to_owned(), |c| format!("({:.4}, {:.4})", c.0, c.1));
        println!(
            "t {:7.3} in {} x {} F {:6.2} fx {:7.2} fy {:6.2} v {:.3} w {:+.3} centre {centre} \
             yaw {:+.4} slide {} {}",
            o.truth.t_s,
            u8::from(o.truth.in_contact),
            o.truth
                .from_left_m
                .map_or_else(|| "-".to_owned(), |x| format!("{x:.4}")),
            o.truth.force_n,
            d.force_x_n,
            d.force_y_n,
            d.v_m_s,
            d.omega_rad_s,
            d.object_yaw_rel_rad.unwrap_or(0.0),
            u8::from(d.sliding),
            corners.join(" ")
        );
    }
}
