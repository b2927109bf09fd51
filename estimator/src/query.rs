//! `cpe-estimator query ROBOT`: ask `cpe/<robot>/latest` and print the JSON answers.
//!
//! [`query_latest`] does the asking: it repeats the `get` until at least one estimator answers
//! or the timeout passes (a fresh session needs a moment to connect and learn the queryables).
//! `ROBOT` may be a key chunk such as `*`, and then every robot answers once. [`run`] prints
//! one JSON object per robot on stdout and fails with a clear message when nobody answers,
//! telling "nothing reachable at the endpoints" (no router or peer linked: the bridge is not up,
//! or `--connect` names the wrong place) from "connected, but no estimator answered" (naming
//! the robots whose estimators are up). With no Zenoh flag it connects to the robot's router,
//! `tcp/127.0.0.1:7447`.

use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_protocol::keys::Topic;
use cpe_protocol::RobotPattern;
use cpe_runtime::zenoh_args::Role;
use cpe_runtime::{ZenohArgs, ZenohContext};

/// `cpe-estimator query` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct QueryArgs {
    /// Robot id, or `*` for every robot.
    pub robot: RobotPattern,
    /// How long to wait for an answer, ms.
    #[arg(long, value_name = "MS", default_value_t = 2000)]
    pub timeout_ms: u64,
    /// Pretty-print the JSON (default: one object per line).
    #[arg(long)]
    pub pretty: bool,
    /// Zenoh session flags.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// One robot's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    /// The key it answered on, `cpe/<robot>/latest`.
    pub key: String,
    /// The parsed `{"torque", "pose", "contact", …}` object.
    pub json: serde_json::Value,
}

/// What came back from a `latest` query.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Answers {
    /// Good answers, sorted by key.
    pub ok: Vec<Answer>,
    /// Error replies (for example an estimator that has no sample yet) and unparsable payloads.
    pub errors: Vec<String>,
}

/// Ask `cpe/<robot>/latest` until someone answers or `timeout` passes.
pub async fn query_latest(
    session: &zenoh::Session,
    robot: &RobotPattern,
    timeout: Duration,
) -> anyhow::Result<Answers> {
    let key = Topic::Latest.pattern(robot);
    let deadline = Instant::now() + timeout;
    loop {
        let remaining = deadline.saturating_duration_since(Instant::now());
        let replies = session
            .get(&key)
            .timeout(remaining.max(Duration::from_millis(1)))
            .await
            .zenoh_context(|| format!("cannot query {key}"))?;
        let mut answers = Answers::default();
        while let Ok(reply) = replies.recv_async().await {
            match reply.result() {
                Ok(sample) => {
                    let bytes = sample.payload().to_bytes();
                    match serde_json::from_slice(&bytes) {
                        Ok(json) => answers.ok.push(Answer {
                            key: sample.key_expr().to_string(),
                            json,
                        }),
                        Err(e) => answers
                            .errors
                            .push(format!("{}: not JSON: {e}", sample.key_expr())),
                    }
                }
                Err(err) => answers
                    .errors
                    .push(String::from_utf8_lossy(&err.payload().to_bytes()).into_owned()),
            }
        }
        if !answers.ok.is_empty() || !answers.errors.is_empty() || Instant::now() >= deadline {
            answers.ok.sort_by(|a, b| a.key.cmp(&b.key));
            return Ok(answers);
        }
        // Nobody reachable yet: the session may still be connecting. Try again shortly.
        tokio::time::sleep(
            Duration::from_millis(50).min(deadline.saturating_duration_since(Instant::now())),
        )
        .await;
    }
}

/// `cpe-estimator query`: print each answer as JSON; fail when nothing answers in time.
pub async fn run(args: QueryArgs) -> anyhow::Result<()> {
    let timeout = Duration::from_millis(args.timeout_ms);
    let zenoh = args.zenoh.clone().or_default_for(Role::ConnectsToRouter);
    let unreachable = |connect: &[String]| {
        anyhow::anyhow!(
            "cannot reach {}: no zenoh router or peer answered there within {} ms (is the \
             robot's cpe-bridge, or the router, up there, and does --connect name it?)",
            if connect.is_empty() {
                String::from("any zenoh router or peer (no --connect given)")
            } else {
                connect.join(", ")
            },
            args.timeout_ms
        )
    };
    // A client's open waits for its router: bound it by the same timeout.
    let session = match tokio::time::timeout(timeout, zenoh.open()).await {
        Ok(opened) => opened?,
        Err(_) => return Err(unreachable(&zenoh.connect)),
    };
    let answers = query_latest(&session, &args.robot, timeout).await;
    let links = cpe_runtime::presence::linked(&session).await;
    let estimators = if answers.as_ref().is_ok_and(|a| a.ok.is_empty()) && links > 0 {
        cpe_runtime::presence::alive_robots(&session, "estimator").await
    } else {
        Vec::new()
    };
    if let Err(e) = session.close().await {
        tracing::debug!(cause = %e, "closing the zenoh session");
    }
    let answers = answers?;
    for e in &answers.errors {
        tracing::warn!(reply = %e, "an estimator answered with an error");
    }
    if answers.ok.is_empty() {
        if answers.errors.is_empty() && links == 0 {
            return Err(unreachable(&zenoh.connect));
        }
        let why = if !answers.errors.is_empty() {
            format!("the answers were errors: {}", answers.errors.join("; "))
        } else if estimators.is_empty() {
            format!(
                "connected ({links} zenoh router(s)/peer(s) linked), but no estimator is up for \
                 any robot: is `cpe-estimator run` running, and connected to the same router?"
            )
        } else {
            format!(
                "connected, but estimators are up only for: {} (is the robot id right?)",
                estimators.join(", ")
            )
        };
        anyhow::bail!(
            "no estimator answered {} within {} ms: {why}",
            Topic::Latest.pattern(&args.robot),
            args.timeout_ms
        );
    }
    let mut out = std::io::stdout().lock();
    for a in &answers.ok {
        let text = if args.pretty {
            serde_json::to_string_pretty(&a.json)
        } else {
            serde_json::to_string(&a.json)
        }
        .context("cannot format an answer")?;
        use std::io::Write;
        writeln!(out, "{text}").context("cannot write to stdout")?;
    }
    Ok(())
}
