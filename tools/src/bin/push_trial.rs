//! One pushing trial with a trace, or a whole grid: the pushing benchmark's harness
//! (`cpe_tools::pushing`) from the command line, for tuning on the tuning grid.
//!
//! ```sh
//! cargo run --release -p cpe-tools --bin push_trial -- --grid tests/grids/pushing-tuning.json \
//!     --trial 12 --controller cpe --trace 5
//! cargo run --release -p cpe-tools --bin push_trial -- --grid tests/grids/pushing-tuning.json \
//!     --set '{"gains": {"lateral_gain_per_m": 3}}'          # the whole grid, one table
//! ```
//!
//! Flags: `--grid FILE` (required); `--trial ID` (one trial; without it, every trial of the grid
//! and the table); `--controller open_loop|cpe|oracle` (repeatable; default all three);
//! `--trace N` (a line every N ticks of 20 ms, one trial only); `--set JSON` (merged into the
//! pusher's config, repeatable); `--dither` (the grid's dither study instead of its trials);
//! `--kind KIND` (only the trials of that path kind); `--threads N` (default 2); `--json FILE`
//! (every result, one JSON line each).

use anyhow::{bail, Context};
use cpe_tools::pushing::{
    dither_report, dither_study, merge, report, run_all, run_trial, Controller, GridFile,
    RunOptions,
};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let mut grid = None;
    let mut trial = None;
    let mut controllers = Vec::new();
    let mut opts = RunOptions::default();
    let mut dither = false;
    let mut kind = None;
    let mut threads = 2usize;
    let mut json_out = None;
    while let Some(a) = args.next() {
        let mut value = || args.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--grid" => grid = Some(value()?),
            "--trial" => trial = Some(value()?.parse::<usize>().context("--trial")?),
            "--controller" => {
                let v = value()?;
                controllers.push(match v.as_str() {
                    "open_loop" => Controller::OpenLoop,
                    "cpe" => Controller::Cpe,
                    "oracle" => Controller::Oracle,
                    _ => bail!("--controller: open_loop, cpe or oracle, not {v:?}"),
                });
            }
            "--trace" => opts.trace_every = value()?.parse().context("--trace")?,
            "--set" => {
                let v: serde_json::Value =
                    serde_json::from_str(&value()?).context("--set takes a JSON object")?;
                if opts.patch.is_null() {
                    opts.patch = serde_json::json!({});
                }
                merge(&mut opts.patch, &v);
            }
            "--dither" => dither = true,
            "--kind" => kind = Some(value()?),
            "--threads" => threads = value()?.parse().context("--threads")?,
            "--json" => json_out = Some(value()?),
            other => bail!("unknown argument {other:?} (see the source's doc for the flags)"),
        }
    }
    let grid = GridFile::read(std::path::Path::new(
        &grid.context("--grid FILE is required")?,
    ))?;
    if controllers.is_empty() {
        controllers = Controller::ALL.to_vec();
    }
    let mut specs = if dither {
        grid.dither_study.clone()
    } else {
        grid.trials()
    };
    if let Some(k) = &kind {
        specs.retain(|s| s.path.kind() == k);
    }
    let start = std::time::Instant::now();
    if let Some(id) = trial {
        let spec = specs
            .iter()
            .find(|s| s.id == id)
            .with_context(|| format!("no trial {id} in grid {}", grid.name))?;
        println!("{}", serde_json::to_string(spec)?);
        for c in controllers {
            let r = run_trial(spec, c, &opts)?;
            println!("{}", serde_json::to_string(&r)?);
        }
        return Ok(());
    }
    if dither {
        let rows = dither_study(&specs, &opts, threads)?;
        let (table, json) = dither_report(&rows);
        print!("{table}");
        println!("{}", serde_json::to_string(&json)?);
    } else {
        let results = run_all(&specs, &controllers, &opts, threads)?;
        if let Some(path) = &json_out {
            let lines: Vec<String> = results
                .iter()
                .map(serde_json::to_string)
                .collect::<Result<_, _>>()?;
            std::fs::write(path, lines.join("\n") + "\n")
                .with_context(|| format!("cannot write {path}"))?;
        }
        let (table, json) = report(&grid.name, &results);
        print!("{table}");
        println!("{}", serde_json::to_string(&json)?);
    }
    eprintln!("{:.1} s", start.elapsed().as_secs_f64());
    Ok(())
}
