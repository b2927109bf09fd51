//! Development probe: print a scenario's truth every N ms.
use cpe_sim::Simulator;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map(String::as_str).unwrap_or("straight_left");
    let every: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let t0: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0.0);
    let t1: f64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(1e9);
    let mut sim = Simulator::new(name, 7).expect("scenario");
    let mut k = 0u64;
    while let Some(o) = sim.next_sample() {
        k += 1;
        if k % every != 0 || o.truth.t_s < t0 || o.truth.t_s > t1 {
            continue;
        }
        let d = &o.detail;
        let corners: Vec<String> = d
            .object
            .map(|i| {
                sim.plant().objects[i]
                    .corners
                    .iter()
                    .map(|c| {
                        format!(
                            "{}{:.1}/{:.1}",
                            if c.sliding { "S" } else { "" },
                            c.normal_n,
                            c.tangential_n
                        )
                    })
                    .collect()
            })
            .unwrap_or_default();
        println!(
            "t {:6.3} in {} x {:?} F {:6.2} fx {:6.2} fy {:6.2} v {:.3} w {:.3} centre {:?} yaw {:?} sl {} {:?}",
            o.truth.t_s,
            o.truth.in_contact as u8,
            o.truth.from_left_m.map(|x| (x * 1e4).round() / 1e4),
            o.truth.force_n,
            d.force_x_n,
            d.force_y_n,
            d.v_m_s,
            d.omega_rad_s,
            d.object_centre_body_m.map(|c| ((c.0 * 1e4).round() / 1e4, (c.1 * 1e4).round() / 1e4)),
            d.object_yaw_rel_rad.map(|y| (y * 1e4).round() / 1e4),
            d.sliding as u8,
            corners
        );
    }
}
