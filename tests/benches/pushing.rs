//! The pushing benchmark: the pusher on cpe's estimates against the same pusher on the truth
//! and an open-loop path follower, over a grid of trials in the in-process simulator (no Zenoh).
//!
//! `cargo bench -p cpe-tests --bench pushing` runs the tuning grid
//! (`tests/grids/pushing-tuning.json`); `CPE_PUSH_GRID=FILE` (or `-- --grid FILE`) runs another,
//! e.g. the held-out grid `tests/grids/pushing-held-out.json`, which is scored once, at the end
//! (docs/decisions/0031-the-pushing-law.md). `CPE_PUSH_THREADS=N` (default 2) runs trials in
//! parallel; `CPE_PUSH_SET=JSON` is merged into the pusher's config (as `push_trial --set`).
//!
//! Prints the table by path kind and controller (success, max and RMS lateral deviation of the
//! box's centre, final distance, time, recoveries), the trials within Lynch and Mason's slide
//! bound (`cpe_tools::pushing::SlideBound`), the targets, then the grid's dither study (cpe with
//! and without the depth dither on deep boxes on constant arcs), and one JSON line. The harness
//! is `cpe_tools::pushing`; the same seed gives the same figures on every machine.

use anyhow::Context;
use cpe_tests::pushing::{
    dither_report, dither_study, report, run_all, Controller, GridFile, RunOptions,
};

fn main() -> anyhow::Result<()> {
    let start = std::time::Instant::now();
    let mut args = std::env::args().skip(1);
    let mut grid = std::env::var("CPE_PUSH_GRID").ok();
    while let Some(a) = args.next() {
        if a == "--grid" {
            grid = Some(args.next().context("--grid needs a file")?);
        }
    }
    let grid = grid.map_or_else(
        || std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("grids/pushing-tuning.json"),
        std::path::PathBuf::from,
    );
    let threads: usize = match std::env::var("CPE_PUSH_THREADS") {
        Ok(v) => v
            .trim()
            .parse()
            .ok()
            .filter(|n| (1..=64).contains(n))
            .with_context(|| format!("CPE_PUSH_THREADS: 1 to 64 threads, not {v:?}"))?,
        Err(_) => 2,
    };
    let opts = RunOptions {
        patch: match std::env::var("CPE_PUSH_SET") {
            Ok(v) => serde_json::from_str(&v).context("CPE_PUSH_SET takes a JSON object")?,
            Err(_) => serde_json::Value::Null,
        },
        ..RunOptions::default()
    };
    let file = GridFile::read(&grid)?;
    println!("grid file {} ({})", grid.display(), file.about);
    let specs = file.trials();
    let results = run_all(&specs, &Controller::ALL, &opts, threads)?;
    let (table, grid_json) = report(&file.name, &results);
    print!("{table}");
    let dither_json = if file.dither_study.is_empty() {
        serde_json::Value::Null
    } else {
        let rows = dither_study(&file.dither_study, &opts, threads)?;
        let (table, json) = dither_report(&rows);
        print!("\n{table}");
        json
    };
    let elapsed_s = start.elapsed().as_secs_f64();
    println!("{elapsed_s:.1} s on {threads} threads");
    println!(
        "{}",
        serde_json::json!({
            "bench": "pushing",
            "grid_file": grid.display().to_string(),
            "results": grid_json,
            "dither_study": dither_json,
            "elapsed_s": elapsed_s,
            "threads": threads,
        })
    );
    Ok(())
}
