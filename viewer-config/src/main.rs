//! `cpe-viewer`: thin main. Sets up logging, parses the args, wires Ctrl-C/SIGTERM to a
//! cancellation token and calls the library's `run`.

use anyhow::Context;
use clap::Parser;
use cpe_viewer::cli::{Cli, Command};
use tokio_util::sync::CancellationToken;

/// The demo's console is its status line and its final table: the simulated firmware's debug
/// prints (firmware text, INFO in the bridge) stay out of it (`RUST_LOG` brings them back).
const DEMO_LOG_FILTER: &str = "info,zenoh=error,re_=warn,cpe_bridge::outlet=warn";

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Demo(_) => cpe_runtime::app::init_logging_with(DEMO_LOG_FILTER),
        _ => cpe_runtime::app::init_logging(),
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime");
    cpe_runtime::app::exit_code(runtime.and_then(|rt| rt.block_on(real_main(cli))))
}

async fn real_main(cli: Cli) -> anyhow::Result<()> {
    let cancel = CancellationToken::new();
    match cli.command {
        Command::Log(args) => {
            let mut opts = args.options()?;
            cpe_runtime::app::cancel_on_signals(cancel.clone());
            // The web viewer first: a busy port is an error before anything else starts.
            let web = match args.web_options() {
                Some(w) => {
                    let viewer = cpe_viewer::web::WebViewer::start(&w)
                        .await
                        .context("--web")?;
                    opts.connect.push(viewer.grpc_url());
                    tracing::info!(grpc = %viewer.grpc_url(), "{}", viewer.invitation());
                    Some(viewer)
                }
                None => None,
            };
            // A client waits here for its router; Ctrl-C/SIGTERM still ends it.
            let Some(session) = args.zenoh().open_until_cancelled(&cancel).await? else {
                return Ok(());
            };
            let report = cpe_viewer::logger::run(session, opts, cancel).await?;
            tracing::info!(
                received = report.counts.received,
                dropped = report.dropped(),
                decode_errors = report.counts.decode_errors,
                missed = report.counts.missed,
                out_of_order = report.counts.out_of_order,
                files = ?report.files(),
                "logger stopped"
            );
            if let Some(web) = web {
                web.stop().await;
            }
        }
        Command::Blueprint(args) => {
            let n = cpe_viewer::blueprint_file::write(&args.out, &args.robots)?;
            println!("wrote {} ({n} blueprint messages)", args.out.display());
        }
        Command::Offline(args) => {
            tokio::task::spawn_blocking(move || cpe_viewer::offline::run_cli(&args))
                .await
                .context("the offline run panicked")??;
        }
        Command::Demo(args) => {
            cpe_runtime::app::cancel_on_signals(cancel.clone());
            let web = args.web_options();
            let opts = cpe_viewer::demo::DemoOptions {
                seconds: args.seconds,
                scenario: args.scenario,
                save: args.save,
                connect: args.connect,
                seed: args.seed,
                web,
                ..cpe_viewer::demo::DemoOptions::default()
            };
            cpe_viewer::demo::run(opts, cancel)
                .await
                .context("demo failed")?;
        }
    }
    Ok(())
}
