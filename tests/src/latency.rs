//! Latency benchmarks' shared pieces: percentiles, and the bare Zenoh hop that each one measures
//! in the same run as its baseline (the machines are shared: a ratio to a baseline taken at the
//! same time means more than a figure alone).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cpe_runtime::ZenohArgs;

/// The `p`-quantile (0–1) of `sorted`, nearest rank; NaN when empty.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

/// p50, p99, max and the count of `v`.
pub fn stats(mut v: Vec<f64>) -> (f64, f64, f64, usize) {
    v.sort_by(f64::total_cmp);
    (
        percentile(&v, 0.5),
        percentile(&v, 0.99),
        v.last().copied().unwrap_or(f64::NAN),
        v.len(),
    )
}

/// A loopback peer session listening on `listen` and connecting to `connect`.
pub async fn open(listen: &[&str], connect: &[&str]) -> zenoh::Session {
    ZenohArgs::loopback(listen, connect)
        .open()
        .await
        .expect("zenoh session")
}

/// Put→callback latencies of `n` puts every `period` over a bare hop between two loopback
/// sessions, ms.
pub async fn bare_hop(n: u64, period: Duration) -> Vec<f64> {
    let a = open(&["tcp/127.0.0.1:0"], &[]).await;
    let ep = cpe_runtime::presence::tcp_endpoint(&a)
        .await
        .expect("endpoint");
    let b = open(&[], &[ep.as_str()]).await;
    let sent: Arc<Mutex<Vec<Instant>>> = Arc::default();
    let lat: Arc<Mutex<Vec<f64>>> = Arc::default();
    let _sub = {
        let (sent, lat) = (Arc::clone(&sent), Arc::clone(&lat));
        b.declare_subscriber("cpe-bench/hop")
            .callback(move |s| {
                let i: usize = String::from_utf8_lossy(&s.payload().to_bytes())
                    .parse()
                    .unwrap_or(usize::MAX);
                if let Some(t) = sent.lock().expect("sent").get(i) {
                    lat.lock()
                        .expect("lat")
                        .push(t.elapsed().as_secs_f64() * 1e3);
                }
            })
            .await
            .expect("subscribe")
    };
    cpe_runtime::publish::wait_declarations_reach(&b, &a, Duration::from_secs(10))
        .await
        .expect("declarations");
    let mut tick = tokio::time::interval(period);
    for i in 0..n {
        tick.tick().await;
        sent.lock().expect("sent").push(Instant::now());
        a.put("cpe-bench/hop", i.to_string()).await.expect("put");
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let v = lat.lock().expect("lat").clone();
    v
}
