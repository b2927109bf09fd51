#!/usr/bin/env python3
"""Read a cpe .rrd recording back with the official rerun-sdk and check what it holds.

Usage:
  check_rrd.py FILE.rrd --robot r1 [--truth-tol-m 0.03] [--min-contact-rows N]
               [--require-blueprint] [--min-t-s T] [--require-truth] [--entities a,b,...]
               [--gaps-over S] [--series-stats ENTITY,...]

Prints one JSON line with what it found (`entity_paths`: every entity path of the recording;
`timelines`, `entity_timelines`: the timelines of the recording and of each entity); exits 0 when every check passes, 1 when one fails,
2 when rerun-sdk is missing (install: pip install -r tests/python/requirements.txt).
The checks:
  * every required entity path exists in the recording store;
  * (--require-truth) over the last second of the estimated contact series
    (/R/contact/from_left_m, first value), its median is within --truth-tol-m of the median
    true position (/R/truth/from_left_m) over the same second;
  * (--require-blueprint) the file holds a blueprint store with views in it;
  * (--min-t-s) the newest mbed_time in the file is at least T seconds.
With --gaps-over S it also reports (no check) the gaps longer than S in each robot's
contact/force_n and truth/force_n series, each with whether a NaN row breaks the line there.
With --series-stats it also reports (no check), as `series`, for each entity path given: its
data rows (NaN break rows left out), distinct mbed_time values, duplicates (rows at a time
already seen), out_of_order (rows earlier than the row before them, in the order the file
holds them; rerun may order a chunk's rows by another of its timelines, so this is not always
the order they were logged in; `out_of_order_at`: the first five such (previous, row) time
pairs), the first and last time and the largest step
between consecutive distinct times; with --series-times also every distinct time, in ms.
"""
import argparse
import json
import math
import statistics
import sys

try:
    import pyarrow as pa
    import rerun as rr
    from rerun.experimental import RrdReader
except ImportError as e:  # pragma: no cover
    print(f"rerun-sdk is missing ({e}): pip install -r tests/python/requirements.txt", file=sys.stderr)
    sys.exit(2)


def time_values(col):
    """A time column as Python values; durations as integer nanoseconds (to_pylist would make
    timedeltas, which cannot hold a time that is not a whole microsecond)."""
    if pa.types.is_duration(col.type):
        return col.cast(pa.int64()).to_pylist()
    return col.to_pylist()


def chunk_rows(chunk, timeline="mbed_time"):
    """(times_s, values) pairs of a Scalars chunk: values = list of floats per row."""
    rb = chunk.to_record_batch()
    names = rb.schema.names
    tcol = next((n for n in names if n == timeline), None)
    scol = next((n for n in names if n.endswith(":scalars")), None)
    if scol is None:
        return []
    times = time_values(rb.column(tcol)) if tcol else [None] * rb.num_rows
    vals = rb.column(scol).to_pylist()
    out = []
    for t, v in zip(times, vals):
        # NaN rows are the logger's line breaks between contacts, not data.
        if v is None or not v or any(x != x for x in v):
            continue
        if t is not None and hasattr(t, "total_seconds"):
            t = t.total_seconds()
        elif t is not None:
            t = float(t) / 1e9
        out.append((t, list(v)))
    return out


def chunk_breaks(chunk, timeline="mbed_time"):
    """Times of a Scalars chunk's NaN rows: the logger's line breaks."""
    rb = chunk.to_record_batch()
    names = rb.schema.names
    scol = next((n for n in names if n.endswith(":scalars")), None)
    if scol is None or timeline not in names:
        return []
    out = []
    for t, v in zip(time_values(rb.column(timeline)), rb.column(scol).to_pylist()):
        if t is None or not v or not any(x != x for x in v):
            continue
        out.append(t.total_seconds() if hasattr(t, "total_seconds") else float(t) / 1e9)
    return out


def find_gaps(rows, breaks, over_s):
    """Gaps longer than over_s between consecutive data rows, each with whether a NaN row
    (a line break) lies inside it."""
    ts = sorted(t for t, _ in rows if t is not None)
    gaps = []
    for a, b in zip(ts, ts[1:]):
        if b - a > over_s:
            gaps.append({"from_s": a, "to_s": b, "s": b - a,
                         "broken": any(a < x < b for x in breaks)})
    return gaps


def series_stats(rows, with_times):
    """What --series-stats reports of one series' (time, values) rows, in file order; with
    `with_times`, also every distinct time in whole milliseconds (`times_ms`)."""
    times = [t for t, _ in rows if t is not None]
    distinct = sorted(set(times))
    disorder = [(a, b) for a, b in zip(times, times[1:]) if b < a]
    steps = [b - a for a, b in zip(distinct, distinct[1:])]
    return {
        "rows": len(times),
        "distinct": len(distinct),
        "duplicates": len(times) - len(distinct),
        "out_of_order": len(disorder),
        "out_of_order_at": disorder[:5],
        "first_s": distinct[0] if distinct else None,
        "last_s": distinct[-1] if distinct else None,
        "max_step_s": max(steps) if steps else None,
        **({"times_ms": sorted({round(t * 1000) for t in distinct})} if with_times else {}),
    }


def chunk_timelines(chunk):
    """Names of the timelines a chunk has (its index columns; row ids and components excluded)."""
    out = []
    for field in chunk.to_record_batch().schema:
        meta = {k.decode(): v.decode() for k, v in (field.metadata or {}).items()}
        if meta.get("rerun:kind") == "index":
            out.append(field.name)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rrd")
    ap.add_argument("--robot", default="r1")
    ap.add_argument("--truth-tol-m", type=float, default=0.03)
    ap.add_argument("--force-tol", type=float, default=0.15,
                    help="with --require-truth: the estimated force magnitude's median over the "
                         "last second of contact within this fraction of the truth's")
    ap.add_argument("--min-contact-rows", type=int, default=1)
    ap.add_argument("--require-blueprint", action="store_true")
    ap.add_argument("--require-truth", action="store_true")
    ap.add_argument("--min-t-s", type=float, default=None)
    ap.add_argument("--entities", default=None, help="comma-separated entity paths to require")
    ap.add_argument("--statics-only", action="store_true",
                    help="require only the static drawing (body, bumper), e.g. an idle rotated file")
    ap.add_argument("--gaps-over", type=float, default=None,
                    help="report (as `gaps`) every gap longer than S s of mbed_time in each "
                         "robot's contact/force_n and truth/force_n, and whether a NaN row "
                         "breaks the line there")
    ap.add_argument("--series-stats", default=None,
                    help="comma-separated entity paths: report rows, duplicates, order and "
                         "steps of each (as `series`)")
    ap.add_argument("--series-times", action="store_true",
                    help="with --series-stats: also list each series' distinct times, in ms")
    ap.add_argument("--require-footer", action="store_true",
                    help="the file must be complete (footer/manifest written on close)")
    a = ap.parse_args()
    robots = [x for x in a.robot.split(",") if x]

    reader = RrdReader(a.rrd)
    recordings = reader.recordings()
    blueprints = reader.blueprints()
    failures = []
    if not recordings:
        failures.append("no recording store in the file")
        print(json.dumps({"ok": False, "failures": failures}))
        return 1

    entities = set()
    entity_timelines = {}
    series = {}
    breaks = {}
    max_t = None
    for chunk in reader.stream(store=recordings[0]):
        path = chunk.entity_path
        entities.add(path)
        entity_timelines.setdefault(path, set()).update(chunk_timelines(chunk))
        if a.gaps_over is not None:
            breaks.setdefault(path, []).extend(chunk_breaks(chunk))
        rows = chunk_rows(chunk)
        if rows:
            series.setdefault(path, []).extend(rows)
            ts = [t for t, _ in rows if t is not None]
            if ts:
                max_t = max(ts) if max_t is None else max(max_t, max(ts))

    required = []
    for r in robots:
        if a.statics_only:
            required += [f"/{r}/world/robot/body", f"/{r}/world/robot/bumper"]
            continue
        required += [
            f"/{r}/torque/left", f"/{r}/torque/right", f"/{r}/contact/force_n",
            f"/{r}/contact/force_magnitude_n",
            f"/{r}/contact/in_contact", f"/{r}/world/robot", f"/{r}/world/robot/body",
            f"/{r}/world/trajectory",
        ]
        if a.require_truth:
            required += [f"/{r}/contact/from_left_m", f"/{r}/truth/from_left_m"]
    if a.entities:
        required += [e for e in a.entities.split(",") if e]
    missing = [e for e in required if e not in entities]
    if missing:
        failures.append(f"missing entities: {missing}")

    result = {
        "entities": len(entities),
        "entity_paths": sorted(entities),
        "timelines": sorted(set().union(*entity_timelines.values()) if entity_timelines else []),
        "entity_timelines": {p: sorted(t) for p, t in sorted(entity_timelines.items())},
        "recordings": len(recordings),
        "blueprints": len(blueprints),
        "max_mbed_time_s": max_t,
        "robots": {},
    }
    for r in robots:
        check_contact(a, r, series, result, failures)
        if a.gaps_over is not None:
            result["robots"][r]["gaps"] = {
                name: find_gaps(series.get(f"/{r}/{name}", []),
                                breaks.get(f"/{r}/{name}", []), a.gaps_over)
                for name in ("contact/force_n", "truth/force_n")
            }
    if a.series_stats:
        result["series"] = {
            p: series_stats(series.get(p, []), a.series_times)
            for p in a.series_stats.split(",") if p
        }
    if a.require_footer:
        try:
            reader.store(store=recordings[0])
            result["footer"] = True
        except Exception as e:  # noqa: BLE001 - report any reader failure
            result["footer"] = False
            failures.append(f"file is not complete (no footer/manifest): {e}")
    if a.require_blueprint:
        if not blueprints:
            failures.append("no blueprint store in the file")
        else:
            # The logger re-sends the layout when robots appear: judge the fullest one.
            best = 0
            for bp in blueprints:
                views = set()
                for chunk in reader.stream(store=bp):
                    if chunk.entity_path.startswith("/view/"):
                        views.add(chunk.entity_path.split("/")[2])
                best = max(best, len(views))
            views = range(best)
            result["blueprint_views"] = best
            if len(views) < 4 * len(robots):
                failures.append(f"blueprint has only {len(views)} views for {len(robots)} robot(s)")
    if a.min_t_s is not None and (max_t is None or max_t < a.min_t_s):
        failures.append(f"newest mbed_time {max_t} < {a.min_t_s}")
    result["ok"] = not failures
    result["failures"] = failures
    print(json.dumps(result))
    return 0 if not failures else 1


def check_contact(a, r, series, result, failures):
    """The estimated contact series of robot r ends near its truth."""
    mine = {}
    result["robots"][r] = mine
    est = sorted((t, v) for t, v in series.get(f"/{r}/contact/from_left_m", []) if t is not None)
    truth = sorted((t, v) for t, v in series.get(f"/{r}/truth/from_left_m", []) if t is not None)
    mine["contact_rows"] = len(est)
    mine["truth_rows"] = len(truth)
    if a.require_truth:
        if len(est) < a.min_contact_rows:
            failures.append(f"{r}: only {len(est)} contact position rows (< {a.min_contact_rows})")
        elif not truth:
            failures.append(f"{r}: no truth rows")
        else:
            # Compare the estimate with the truth over the last second of the estimated series,
            # by their medians: at the instant a box separates, the simulator's true centre of
            # pressure jumps to the box's corner, which no estimate can (or should) follow.
            t_last, v_last = est[-1]
            window = [v[0] for t, v in est if t_last - 1.0 < t <= t_last + 1e-9]
            before = [v[0] for t, v in truth if t_last - 1.0 < t <= t_last + 1e-9]
            if not before:
                before = [v[0] for t, v in truth if t <= t_last + 1e-9][-1:] or [truth[0][1][0]]
            true_x = statistics.median(before)
            est_x = statistics.median(window)
            mine.update({"last_est_m": est_x, "truth_m": true_x, "error_m": est_x - true_x})
            if abs(est_x - true_x) > a.truth_tol_m:
                failures.append(f"{r}: contact series ends at {est_x:.4f} m, truth {true_x:.4f} m (> {a.truth_tol_m} m)")
            if len(v_last) != 3:
                failures.append(f"{r}: contact rows should be [estimate, +1σ, −1σ], got {len(v_last)} values")
            # The force magnitude (NaN out of contact) against the truth's, which is a magnitude.
            last_s = lambda path: [v[0] for t, v in series.get(path, [])  # noqa: E731
                                   if t is not None and t_last - 1.0 < t <= t_last + 1e-9
                                   and v and math.isfinite(v[0])]
            mag = last_s(f"/{r}/contact/force_magnitude_n")
            true_f = last_s(f"/{r}/truth/force_n")
            if not mag:
                failures.append(f"{r}: no force magnitude rows in the last second of contact")
            elif true_f:
                est_f, want_f = statistics.median(mag), statistics.median(true_f)
                mine.update({"force_magnitude_n": est_f, "truth_force_n": want_f})
                if abs(est_f - want_f) > a.force_tol * max(abs(want_f), 1.0):
                    failures.append(f"{r}: force magnitude {est_f:.2f} N, truth {want_f:.2f} N "
                                    f"(> {a.force_tol:.0%})")


if __name__ == "__main__":
    sys.exit(main())
