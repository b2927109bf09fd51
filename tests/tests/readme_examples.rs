//! The README's Python query example (`tests/python/query_example.py`, shown verbatim there)
//! against a running estimator: it gets a `latest` answer and, because it keeps its session
//! open while it listens, thousands of contact messages (it once got 1–6).

use std::time::Duration;

use cpe_bridge::live::LiveSimOptions;
use cpe_protocol::RobotId;
use cpe_runtime::{Mode, ZenohArgs};
use cpe_tests::net::{python, workspace_root};
use tokio_util::sync::CancellationToken;

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_readme_python_query_example_listens_for_its_five_seconds() {
    let py = python();
    let has_zenoh = std::process::Command::new(&py)
        .args(["-c", "import zenoh"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_zenoh {
        assert!(
            !cpe_tests::env::is_root(),
            "the Python zenoh client is missing: pip install -r tests/python/requirements.txt"
        );
        eprintln!("SKIPPED: the Python zenoh client is missing and this is not root");
        return;
    }
    let script_path = workspace_root().join("tests/python/query_example.py");
    let script = std::fs::read_to_string(&script_path).expect("query_example.py");
    let readme = std::fs::read_to_string(workspace_root().join("README.md")).expect("README");
    assert!(
        readme.contains(script.trim()),
        "the README shows tests/python/query_example.py verbatim"
    );

    let router = ZenohArgs::loopback(&["tcp/127.0.0.1:0"], &[])
        .with_mode(Mode::Router)
        .open()
        .await
        .expect("router");
    let endpoint = cpe_runtime::presence::tcp_endpoint(&router)
        .await
        .expect("endpoint");
    let client = || {
        let args = ZenohArgs::loopback(&[], &[endpoint.as_str()]).with_mode(Mode::Client);
        async move { args.open().await.expect("client") }
    };
    let robot = RobotId::new("r1").expect("id");
    let scenario = "straight_center";
    let config = cpe_sim::Simulator::new(scenario, 1)
        .expect("scenario")
        .nominal_config(robot.clone());
    let stop = CancellationToken::new();
    let estimator = tokio::spawn(cpe_estimator::service::run(
        client().await,
        vec![config],
        cpe_estimator::service::ServiceOptions {
            warn_lost: false,
            ..Default::default()
        },
        stop.clone(),
    ));
    cpe_runtime::presence::wait_until_alive(
        &router,
        &robot,
        &["estimator"],
        Duration::from_secs(30),
        &CancellationToken::new(),
    )
    .await
    .expect("estimator up");
    let sim = tokio::spawn(cpe_bridge::live::run(
        client().await,
        LiveSimOptions::new(scenario, 1, robot.clone()),
        stop.clone(),
    ));
    // Let the estimator have a `latest` to answer with.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let out = tokio::task::spawn_blocking({
        let endpoint = endpoint.clone();
        move || {
            std::process::Command::new(py)
                .arg(script_path)
                .arg(endpoint)
                .output()
                .expect("run query_example.py")
        }
    })
    .await
    .expect("join");
    stop.cancel();
    let _ = sim.await;
    let _ = estimator.await;
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "query_example.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("cpe/r1/latest"),
        "a latest answer: {stdout}"
    );
    let n: u64 = stdout
        .lines()
        .last()
        .and_then(|l| l.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .expect("the count line");
    // The estimator publishes contact at the sample rate, 1 kHz: about 5 000 in 5 s.
    assert!(n >= 4000, "{n} contact messages in 5 s: {stdout}");
    router.close().await.expect("close");
}
