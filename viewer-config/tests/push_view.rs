//! The pushing loop in a recording: the pusher's state (`push`), the commands (`cmd`) and the
//! true box (`truth.object_pose`) go through `RerunWriter::handle` into an in-memory stream,
//! and what was logged is read back from its chunks.

use std::collections::BTreeMap;
use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;

use cpe_protocol::command::CmdMsg;
use cpe_protocol::msg::{ContactMsg, ObjectPose, PoseMsg, TruthMsg};
use cpe_protocol::push::{BoxEstimate, PathMsg, PathSegment, PathStart, PushMode, PushMsg};
use cpe_viewer::event::{Event, Payload};
use cpe_viewer::layout::paths;
use cpe_viewer::rerun;
use cpe_viewer::writer::{path_points, RerunWriter, WriterOptions};
use rerun::components::{LineStrip2D, Position2D, Scalar, Text, Vector2D};
use rerun::log::{Chunk, LogMsg};
use rerun::{Arrows2D, LineStrips2D, Points2D, Scalars, TextLog};

/// Everything logged, by entity path, in logging order.
struct Logged(BTreeMap<String, Vec<Chunk>>);

impl Logged {
    fn of(writer: &mut RerunWriter, storage: &rerun::sink::MemorySinkStorage) -> Self {
        writer.flush_series();
        writer.stream().flush_blocking().expect("flush");
        let mut by_path: BTreeMap<String, Vec<Chunk>> = BTreeMap::new();
        for msg in storage.take() {
            if let LogMsg::ArrowMsg(_, arrow) = msg {
                let chunk = Chunk::from_arrow_msg(&arrow).expect("a chunk");
                by_path
                    .entry(chunk.entity_path().to_string())
                    .or_default()
                    .push(chunk);
            }
        }
        Self(by_path)
    }

    fn has(&self, path: &str) -> bool {
        self.0.contains_key(path)
    }

    /// Every row of one component of `path`, in logging order (row ids: the batcher may send
    /// an entity's chunks in any order, one per set of components).
    fn rows<C: rerun::Component + Clone>(
        &self,
        path: &str,
        descr: rerun::ComponentDescriptor,
    ) -> Vec<Vec<C>> {
        let mut rows: Vec<(rerun::log::RowId, Vec<C>)> = self
            .0
            .get(path)
            .into_iter()
            .flatten()
            .filter(|c| c.components().contains_component(descr.component))
            .flat_map(|c| {
                c.row_ids()
                    .zip(c.iter_component::<C>(descr.component))
                    .map(|(id, row)| (id, row.to_vec()))
                    .collect::<Vec<_>>()
            })
            .collect();
        rows.sort_by_key(|(id, _)| *id);
        rows.into_iter().map(|(_, row)| row).collect()
    }
}

fn ev(robot: &str, payload: Payload) -> Event {
    Event {
        robot: Arc::from(robot),
        rx_unix_ns: 1_700_000_000_000_000_000,
        payload,
    }
}

fn memory_writer() -> (RerunWriter, rerun::sink::MemorySinkStorage) {
    let (rec, storage) = rerun::RecordingStreamBuilder::new("cpe-test")
        .send_properties(false)
        .memory()
        .expect("memory stream");
    (RerunWriter::new(rec, WriterOptions::default()), storage)
}

/// The documented example path: 0.3 m straight, a quarter circle of 1.5 m to the left, 0.3 m.
fn example_path() -> PathMsg {
    PathMsg::segments(
        PathStart {
            x_m: 0.55,
            y_m: 0.0,
            heading_rad: 0.0,
        },
        vec![
            PathSegment::Line { length_m: 0.3 },
            PathSegment::Arc {
                radius_m: 1.5,
                angle_rad: FRAC_PI_2,
            },
            PathSegment::Line { length_m: 0.3 },
        ],
    )
}

fn push_msg(t_s: f64, mode: PushMode) -> PushMsg {
    PushMsg {
        t_s,
        mode,
        progress: 0.0,
        s_m: 0.0,
        length_m: 0.6 + 1.5 * FRAC_PI_2,
        lateral_error_m: None,
        heading_error_rad: None,
        box_estimate: None,
        recoveries: 0,
        dither: false,
        v_m_s: 0.0,
        omega_rad_s: 0.0,
        reason: None,
        path: None,
    }
}

fn close(a: [f32; 2], b: [f64; 2], tol: f64) -> bool {
    (f64::from(a[0]) - b[0]).abs() < tol && (f64::from(a[1]) - b[1]).abs() < tol
}

#[test]
fn the_path_the_boxes_the_command_and_the_mode_are_logged() {
    let (mut w, storage) = memory_writer();
    let r = "r1";
    // The true box, as the simulator publishes it.
    let truth = TruthMsg {
        t_s: 1.0,
        seq: 1000,
        x_m: 0.1,
        object_pose: Some(ObjectPose {
            x_m: 0.56,
            y_m: 0.01,
            heading_rad: 0.05,
        }),
        ..TruthMsg::default()
    };
    w.handle(&ev(r, Payload::Truth(truth)));
    // The pusher takes the path: its first state carries it.
    let mut first = push_msg(1.0, PushMode::Approach);
    first.path = Some(example_path());
    first.v_m_s = 0.15;
    w.handle(&ev(r, Payload::Push(Box::new(first.clone()))));
    // Pushing, with a box estimate.
    let mut pushing = push_msg(1.05, PushMode::Push);
    pushing.progress = 0.25;
    pushing.lateral_error_m = Some(0.012);
    pushing.box_estimate = Some(BoxEstimate {
        x_m: 0.9,
        y_m: 0.02,
        heading_rad: 0.1,
        from_left_m: 0.19,
        std_m: 0.004,
        depth_m: 0.15,
        depth_std_m: 0.01,
        live: true,
    });
    w.handle(&ev(r, Payload::Push(Box::new(pushing.clone()))));
    w.handle(&ev(
        r,
        Payload::Cmd(CmdMsg {
            seq: 21,
            v_m_s: 0.2,
            omega_rad_s: 0.1,
            source: Some("pusher".into()),
        }),
    ));
    // Once a second the state carries the same path again: it is not drawn again.
    let mut again = pushing.clone();
    again.t_s = 2.05;
    again.path = Some(example_path());
    w.handle(&ev(r, Payload::Push(Box::new(again))));
    let mut done = push_msg(2.1, PushMode::Done);
    done.progress = 1.0;
    done.reason = Some("the box reached the path's end".into());
    w.handle(&ev(r, Payload::Push(Box::new(done))));

    let logged = Logged::of(&mut w, &storage);

    // The path: drawn once, from the path's start to its end, in about 1 cm steps.
    let strips: Vec<Vec<LineStrip2D>> =
        logged.rows(&paths::push_path(r), LineStrips2D::descriptor_strips());
    assert_eq!(
        strips.len(),
        1,
        "the path is drawn once, not again when unchanged"
    );
    assert_eq!(strips[0].len(), 1, "one strip");
    let pts: Vec<[f32; 2]> = strips[0][0].0.iter().map(|p| p.0).collect();
    let (first_pt, last_pt) = (pts[0], pts[pts.len() - 1]);
    assert!(close(first_pt, [0.55, 0.0], 1e-6), "starts at {first_pt:?}");
    // 0.3 m along X, a quarter turn left of radius 1.5 m, 0.3 m along Y.
    assert!(close(last_pt, [2.35, 1.8], 1e-5), "ends at {last_pt:?}");
    let length_m = 0.6 + 1.5 * FRAC_PI_2;
    assert!(
        pts.len() as f64 >= length_m / 0.0101,
        "{} points for {length_m} m",
        pts.len()
    );
    let step_max = pts
        .windows(2)
        .map(|w| f64::from((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])))
        .fold(0.0, f64::max);
    assert!(step_max <= 0.0101, "steps up to {step_max} m");

    // The box estimate: its centre and its heading.
    let centre: Vec<Vec<Position2D>> =
        logged.rows(&paths::box_estimate(r), Points2D::descriptor_positions());
    // None in the first state (nothing drawn), two states with it, then cleared by the last
    // state, which has none.
    let sizes: Vec<usize> = centre.iter().map(Vec::len).collect();
    assert_eq!(sizes, [1, 1, 0], "{centre:?}");
    assert!(close(centre[0][0].0 .0, [0.9, 0.02], 1e-6));
    let heading: Vec<Vec<Vector2D>> = logged.rows(
        &paths::box_estimate_heading(r),
        Arrows2D::descriptor_vectors(),
    );
    let v = heading[0][0].0 .0;
    assert!(
        (f64::from(v[1]).atan2(f64::from(v[0])) - 0.1).abs() < 1e-6,
        "{v:?}"
    );

    // The true box.
    let true_centre: Vec<Vec<Position2D>> =
        logged.rows(&paths::truth_box(r), Points2D::descriptor_positions());
    assert_eq!(true_centre.len(), 1);
    assert!(close(true_centre[0][0].0 .0, [0.56, 0.01], 1e-6));
    assert!(logged.has(&paths::truth_box_heading(r)));

    // The command, v and ω, under its source.
    let cmd: Vec<Vec<Scalar>> =
        logged.rows(&paths::command(r, "pusher"), Scalars::descriptor_scalars());
    assert_eq!(cmd.len(), 1);
    let vals: Vec<f64> = cmd[0].iter().map(|s| s.0 .0).collect();
    assert_eq!(vals, [0.2, 0.1]);

    // The progress, one row per state.
    let progress: Vec<f64> = logged
        .rows::<Scalar>(&paths::push_progress(r), Scalars::descriptor_scalars())
        .iter()
        .map(|row| row[0].0 .0)
        .collect();
    assert_eq!(progress, [0.0, 0.25, 0.25, 1.0]);
    let lateral: Vec<Vec<Scalar>> =
        logged.rows(&paths::push_lateral_error(r), Scalars::descriptor_scalars());
    assert!(lateral[0][0].0 .0.is_nan(), "no box estimate yet");
    assert_eq!(lateral[1][0].0 .0, 0.012);

    // The mode: a line per change, the reason with the end.
    let modes: Vec<String> = logged
        .rows::<Text>(&paths::push_mode(r), TextLog::descriptor_text())
        .iter()
        .map(|row| row[0].as_str().to_owned())
        .collect();
    assert_eq!(
        modes,
        [
            "pusher: approach",
            "pusher: push",
            "pusher: done: the box reached the path's end"
        ]
    );
}

#[test]
fn a_robot_without_a_pusher_gets_no_pushing_entity() {
    let (mut w, storage) = memory_writer();
    for k in 0..100u64 {
        let t_s = k as f64 * 1e-3;
        w.handle(&ev(
            "real",
            Payload::Pose(PoseMsg {
                t_s,
                seq: k,
                ..PoseMsg::default()
            }),
        ));
        w.handle(&ev(
            "real",
            Payload::Contact(ContactMsg {
                t_s,
                seq: k,
                ..ContactMsg::default()
            }),
        ));
    }
    // A simulator without a box: truth, but no object pose.
    w.handle(&ev(
        "sim",
        Payload::Truth(TruthMsg {
            t_s: 0.5,
            ..TruthMsg::default()
        }),
    ));
    let logged = Logged::of(&mut w, &storage);
    assert!(
        logged.has(&paths::robot_frame("real")),
        "the robot is drawn"
    );
    let extra: Vec<&String> = logged
        .0
        .keys()
        .filter(|p| p.contains("push") || p.contains("command") || p.contains("truth_box"))
        .collect();
    assert!(extra.is_empty(), "entities without a pusher: {extra:?}");
}

#[test]
fn a_polyline_is_drawn_through_its_points() {
    let msg = PathMsg::polyline(vec![[0.55, 0.0], [2.05, 0.0], [2.05, 1.5]]);
    assert_eq!(
        path_points(&msg).expect("a path"),
        [[0.55, 0.0], [2.05, 0.0], [2.05, 1.5]]
    );
    let bad = PathMsg::polyline(vec![[0.0, 0.0]]);
    assert!(
        path_points(&bad).is_err(),
        "a one-point polyline is refused"
    );
}
