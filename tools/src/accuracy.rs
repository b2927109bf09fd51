//! The accuracy bench's results file and the tables the docs show from it.
//!
//! `cargo bench -p cpe-tests --bench accuracy` scores sets of scenarios and writes
//! [`RESULTS_PATH`] (`docs/accuracy/results.json`, a [`Results`]): per scored set, the commit,
//! the date, the seeds and every figure. [`render`] turns that file into the markdown that
//! `README.md` and `docs/accuracy.md` show between [`BEGIN_MARKER`] and [`END_MARKER`], and
//! [`splice`] puts it there. The bench rewrites those regions after it writes the file, and a
//! test (`tests/tests/accuracy_tables.rs`) checks that the committed regions are what the committed
//! file renders to, so no figure in them can drift from the file.
//!
//! A run replaces only the sets it scored: a release scores the held-out set once, and later
//! validation runs keep its figures (each set carries its own commit and date).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

/// Where the bench writes its results, from the workspace root.
pub const RESULTS_PATH: &str = "docs/accuracy/results.json";
/// The documents that show the generated table, from the workspace root.
pub const TABLE_DOCS: [&str; 2] = ["README.md", "docs/accuracy.md"];
/// The line that opens the generated region.
pub const BEGIN_MARKER: &str =
    "<!-- BEGIN generated: accuracy table (cargo bench -p cpe-tests --bench accuracy) -->";
/// The line that closes it.
pub const END_MARKER: &str = "<!-- END generated: accuracy table -->";
/// The sets the docs' table shows, in its order (a set the file does not hold is left out).
pub const TABLE_SETS: [&str; 2] = ["held_out", "validation"];

/// The figures of one scored group of runs (one scenario on its seeds, or a pool), as
/// `cpe_sim::score::Score` defines them.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Figures {
    /// Median absolute error of `from_left_m`, mm.
    pub median_mm: Option<f64>,
    /// Its 95th percentile, mm.
    pub p95_mm: Option<f64>,
    /// Fraction of scored errors within ±1 `std_m`.
    pub within_1std: Option<f64>,
    /// Within ±2 `std_m`.
    pub within_2std: Option<f64>,
    /// Median force-magnitude error, %.
    pub force_err_pct: Option<f64>,
    /// Median half-depth error, mm.
    pub depth_median_mm: Option<f64>,
    /// Worst detection latency, ms (`None`: a contact was missed, or there is none).
    pub latency_ms: Option<f64>,
    /// Fraction of free-motion time flagged as contact.
    pub false_frac: f64,
    /// True contacts.
    pub contacts_true: usize,
    /// Of them detected.
    pub contacts_detected: usize,
}

/// One scenario of a set.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ScenarioResult {
    /// Registry name or generated id.
    pub id: String,
    /// Its kind (`ScenarioKind`, snake case).
    pub kind: String,
    /// What it is, one line.
    pub about: String,
    /// The seeds it was run on.
    pub seeds: Vec<u64>,
    /// Each pipeline with the robot's nominal config, by pipeline name.
    pub pipelines: BTreeMap<String, Figures>,
    /// The default pipeline with the config `calibrate` found (where the robot has a run).
    pub calibrated: Option<Figures>,
    /// The default pipeline told the box's depth ± 10 mm (curves only).
    #[serde(default)]
    pub hinted: Option<Figures>,
}

/// One target of the default pipeline.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// What is measured, for people.
    pub what: String,
    /// The target, for people (`≤ 2 mm`).
    pub target: String,
    /// The value reached, for people (`1.4 mm`; `—` where the set has no such case).
    pub value: String,
    /// Met (`None`: the set has no case it applies to).
    pub pass: Option<bool>,
}

/// One scored set.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SetResults {
    /// The commit the bench ran on (`git rev-parse HEAD`), `+dirty` if the tree had changes.
    pub commit: String,
    /// The date it ran, UTC, `YYYY-MM-DD`.
    pub date: String,
    /// The default pipeline.
    pub default_pipeline: String,
    /// The seeds of the runs, pooled (each scenario's are in its entry).
    pub seeds: Vec<u64>,
    /// The seeds the calibration runs were run with (`run` for each run's own seed).
    pub calibration_seeds: String,
    /// Each scenario.
    pub scenarios: Vec<ScenarioResult>,
    /// The default pipeline pooled over every run of the set.
    pub pooled: Figures,
    /// The same with the calibrated configs (runs of scenarios with a calibration run).
    pub calibrated_pooled: Figures,
    /// The targets, in the order.
    pub targets: Vec<Target>,
}

/// The results file: every set the bench has scored, by set name.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Results {
    /// `accuracy`.
    pub bench: String,
    /// By set name (`held_out`, `validation`, `tuning`).
    pub sets: BTreeMap<String, SetResults>,
}

impl Results {
    /// Parse the file's text.
    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }

    /// The file's text (pretty, with a final newline).
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }
}

/// `v` × `scale` with `prec` decimals, or `-`.
fn num(v: Option<f64>, scale: f64, prec: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |x| format!("{:.*}", prec, x * scale))
}

/// A range of values: `a` alone, or `a–b`.
fn span(values: &[Option<f64>], scale: f64, prec: usize) -> String {
    let v: Vec<f64> = values.iter().flatten().map(|x| x * scale).collect();
    if v.is_empty() {
        return "-".to_owned();
    }
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (a, b) = (format!("{lo:.prec$}"), format!("{hi:.prec$}"));
    if a == b {
        a
    } else {
        format!("{a}–{b}")
    }
}

/// The largest of the values, or `-` (a missing one counts as missing: `missed`).
fn worst(values: &[Option<f64>], scale: f64, prec: usize, none: &str) -> String {
    if values.iter().any(Option::is_none) {
        return none.to_owned();
    }
    let v = values
        .iter()
        .flatten()
        .map(|x| x * scale)
        .fold(f64::NEG_INFINITY, f64::max);
    if v.is_finite() {
        format!("{v:.prec$}")
    } else {
        "-".to_owned()
    }
}

/// median / p95 of one scenario, or over several: the medians' range / the largest p95.
fn error_cell(f: &[&Figures]) -> String {
    let med: Vec<Option<f64>> = f.iter().map(|x| x.median_mm).collect();
    let p95: Vec<Option<f64>> = f.iter().map(|x| x.p95_mm).collect();
    if f.len() == 1 {
        format!("{} / {}", num(med[0], 1.0, 1), num(p95[0], 1.0, 1))
    } else {
        format!("{} / ≤ {}", span(&med, 1.0, 1), worst(&p95, 1.0, 1, "-"))
    }
}

fn coverage_cell(f: &[&Figures]) -> String {
    let c1: Vec<Option<f64>> = f.iter().map(|x| x.within_1std).collect();
    let c2: Vec<Option<f64>> = f.iter().map(|x| x.within_2std).collect();
    format!("{} % / {} %", span(&c1, 100.0, 0), span(&c2, 100.0, 0))
}

/// The kinds in the table's order, with how a row names them.
const KIND_ORDER: [(&str, &str); 13] = [
    ("straight", "straight"),
    ("torque_constant", "torque constants off"),
    ("field_straight", "field robot, straight"),
    ("arc", "arc"),
    ("s_curve", "S-curve"),
    ("field_curve", "field robot, curve"),
    ("slide", "slide"),
    ("creep", "creep"),
    ("corner", "corner-bearing box"),
    ("turning", "turning box"),
    ("mixed", "mixed"),
    ("free_motion", "free motion"),
    ("centred_push", "centred push"),
];

fn set_title(name: &str) -> &str {
    match name {
        "held_out" => "Held-out set (generated)",
        "validation" => "Validation set",
        "tuning" => "Tuning set",
        other => other,
    }
}

/// The markdown of one set: a line saying what was scored, the table (one row per kind), the
/// pooled figures and the targets.
pub fn render_set(name: &str, set: &SetResults) -> String {
    let mut s = String::new();
    let seeds = seeds_text(&set.seeds);
    let _ = writeln!(
        s,
        "**{}**: {} scenarios, seeds {seeds}; commit `{}`, {}; default pipeline `{}`.",
        set_title(name),
        set.scenarios.len(),
        set.commit,
        set.date,
        set.default_pipeline
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "| {} | paper | coupled | **{}** (default) | {} ±1σ / ±2σ | {}, calibrated config | its ±1σ / ±2σ | {}, depth told ± 10 mm | latency |",
        match name {
            "held_out" => "kind (draws)",
            _ => "scenarios (kind)",
        },
        set.default_pipeline,
        set.default_pipeline,
        set.default_pipeline,
        set.default_pipeline
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    let mut kinds: Vec<(&str, &str)> = KIND_ORDER.to_vec();
    for sc in &set.scenarios {
        if !kinds.iter().any(|(k, _)| *k == sc.kind) {
            kinds.push((sc.kind.as_str(), sc.kind.as_str()));
        }
    }
    for (kind, label) in kinds {
        let rows: Vec<&ScenarioResult> = set.scenarios.iter().filter(|r| r.kind == kind).collect();
        if rows.is_empty() {
            continue;
        }
        let first = if name == "held_out" || rows.len() > 3 {
            format!("{label} ({})", rows.len())
        } else {
            let ids: Vec<&str> = rows.iter().map(|r| r.id.as_str()).collect();
            format!("{} ({label})", ids.join(" / "))
        };
        let of =
            |p: &str| -> Vec<&Figures> { rows.iter().filter_map(|r| r.pipelines.get(p)).collect() };
        let def = of(&set.default_pipeline);
        let cal: Vec<&Figures> = rows.iter().filter_map(|r| r.calibrated.as_ref()).collect();
        let free = rows.iter().all(|r| {
            r.pipelines
                .get(&set.default_pipeline)
                .is_some_and(|f| f.contacts_true == 0)
        });
        if free {
            let flagged: Vec<Option<f64>> = rows
                .iter()
                .flat_map(|r| r.pipelines.values().map(|f| Some(f.false_frac)))
                .collect();
            let _ = writeln!(
                s,
                "| {first} | time flagged as contact, every pipeline: {} % | | | | | | | |",
                span(&flagged, 100.0, 2)
            );
            continue;
        }
        let latency: Vec<Option<f64>> = def.iter().map(|f| f.latency_ms).collect();
        let hinted: Vec<&Figures> = rows.iter().filter_map(|r| r.hinted.as_ref()).collect();
        let _ = writeln!(
            s,
            "| {first} | {} | {} | **{}** | {} | {} | {} | {} | ≤ {} ms |",
            error_cell(&of("paper")),
            error_cell(&of("coupled")),
            error_cell(&def),
            coverage_cell(&def),
            if cal.is_empty() {
                "-".to_owned()
            } else {
                error_cell(&cal)
            },
            if cal.is_empty() {
                "-".to_owned()
            } else {
                coverage_cell(&cal)
            },
            if hinted.is_empty() {
                "-".to_owned()
            } else {
                error_cell(&hinted)
            },
            worst(&latency, 1.0, 0, "missed"),
        );
    }
    let _ = writeln!(s);
    let p = &set.pooled;
    let c = &set.calibrated_pooled;
    let _ = writeln!(
        s,
        "Pooled, {}: median / p95 {} / {} mm, ±1σ / ±2σ {} % / {} %; with the calibrated configs {} / {} mm, {} % / {} %.",
        set.default_pipeline,
        num(p.median_mm, 1.0, 1),
        num(p.p95_mm, 1.0, 1),
        num(p.within_1std, 100.0, 0),
        num(p.within_2std, 100.0, 0),
        num(c.median_mm, 1.0, 1),
        num(c.p95_mm, 1.0, 1),
        num(c.within_1std, 100.0, 0),
        num(c.within_2std, 100.0, 0),
    );
    if !set.targets.is_empty() {
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "| target ({}, {}) | value | |",
            set_title(name),
            set.default_pipeline
        );
        let _ = writeln!(s, "|---|---|---|");
        for t in &set.targets {
            let verdict = match t.pass {
                Some(true) => "met",
                Some(false) => "**missed**",
                None => "not scored here",
            };
            let _ = writeln!(s, "| {} {} | {} | {verdict} |", t.what, t.target, t.value);
        }
    }
    s
}

/// Seeds as `a–b` where consecutive, else comma-separated.
fn seeds_text(seeds: &[u64]) -> String {
    let mut v = seeds.to_vec();
    v.sort_unstable();
    v.dedup();
    match (v.first(), v.last()) {
        (Some(a), Some(b)) if v.len() > 2 && (b - a) as usize + 1 == v.len() => format!("{a}–{b}"),
        _ => v.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
    }
}

/// The generated region's content: each of [`TABLE_SETS`] the file holds, in that order.
pub fn render(results: &Results) -> String {
    let mut parts = Vec::new();
    for name in TABLE_SETS {
        if let Some(set) = results.sets.get(name) {
            parts.push(render_set(name, set));
        }
    }
    parts.join("\n")
}

/// Why a document's generated region could not be replaced.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SpliceError {
    /// The opening or closing line is missing, or they are out of order.
    #[error("the document has no generated region (the lines {BEGIN_MARKER:?} … {END_MARKER:?})")]
    NoRegion,
}

/// The region between the markers of `doc` (without the marker lines).
pub fn region(doc: &str) -> Result<&str, SpliceError> {
    let start = doc.find(BEGIN_MARKER).ok_or(SpliceError::NoRegion)? + BEGIN_MARKER.len();
    let start = start + doc[start..].find('\n').ok_or(SpliceError::NoRegion)? + 1;
    let end = start + doc[start..].find(END_MARKER).ok_or(SpliceError::NoRegion)?;
    Ok(&doc[start..end])
}

/// `doc` with its generated region replaced by `table`.
pub fn splice(doc: &str, table: &str) -> Result<String, SpliceError> {
    let old = region(doc)?;
    let start = old.as_ptr() as usize - doc.as_ptr() as usize;
    let end = start + old.len();
    let mut out = String::with_capacity(doc.len() + table.len());
    out.push_str(&doc[..start]);
    out.push_str(table);
    if !table.ends_with('\n') {
        out.push('\n');
    }
    out.push_str(&doc[end..]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figures(median: f64) -> Figures {
        Figures {
            median_mm: Some(median),
            p95_mm: Some(2.0 * median),
            within_1std: Some(0.7),
            within_2std: Some(0.95),
            latency_ms: Some(10.0),
            contacts_true: 1,
            contacts_detected: 1,
            ..Figures::default()
        }
    }

    fn results() -> Results {
        let mut pipelines = BTreeMap::new();
        for (p, m) in [("paper", 9.0), ("coupled", 2.0), ("kalman", 1.5)] {
            pipelines.insert(p.to_owned(), figures(m));
        }
        let set = SetResults {
            commit: "abc".into(),
            date: "2027-01-01".into(),
            default_pipeline: "kalman".into(),
            seeds: vec![101, 102, 103],
            calibration_seeds: "run".into(),
            scenarios: vec![ScenarioResult {
                id: "push".into(),
                kind: "straight".into(),
                about: "a push".into(),
                seeds: vec![101, 102, 103],
                pipelines,
                calibrated: Some(figures(1.0)),
                hinted: None,
            }],
            pooled: figures(1.5),
            calibrated_pooled: figures(1.0),
            targets: vec![Target {
                what: "straight pushes, median".into(),
                target: "≤ 2 mm".into(),
                value: "1.5 mm".into(),
                pass: Some(true),
            }],
        };
        Results {
            bench: "accuracy".into(),
            sets: BTreeMap::from([("validation".to_owned(), set)]),
        }
    }

    #[test]
    fn the_table_shows_the_files_figures() {
        let r = results();
        let table = render(&r);
        assert!(table.contains("| push (straight) | 9.0 / 18.0 | 2.0 / 4.0 | **1.5 / 3.0** | 70 % / 95 % | 1.0 / 2.0 | 70 % / 95 % | - | ≤ 10 ms |"), "{table}");
        assert!(table.contains("commit `abc`, 2027-01-01"), "{table}");
        assert!(table.contains("seeds 101–103"), "{table}");
        assert!(
            table.contains("| straight pushes, median ≤ 2 mm | 1.5 mm | met |"),
            "{table}"
        );
        // The file reads back as written.
        assert_eq!(Results::from_json(&r.to_json()).expect("json"), r);
    }

    #[test]
    fn splicing_replaces_the_region_and_nothing_else() {
        let doc = format!("# Title\n\ntext\n{BEGIN_MARKER}\nold table\n{END_MARKER}\nmore\n");
        let out = splice(&doc, "new table\n").expect("splice");
        assert_eq!(
            out,
            format!("# Title\n\ntext\n{BEGIN_MARKER}\nnew table\n{END_MARKER}\nmore\n")
        );
        assert_eq!(region(&out), Ok("new table\n"));
        assert_eq!(splice("no region", "x"), Err(SpliceError::NoRegion));
        assert_eq!(
            splice(&format!("{END_MARKER}\n{BEGIN_MARKER}\n"), "x"),
            Err(SpliceError::NoRegion)
        );
    }
}
