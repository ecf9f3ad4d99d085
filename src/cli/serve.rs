//! `travd serve`: the long-running service.

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::Args;

use super::CliError;
use crate::app::{ServeConfig, serve_until, shutdown_signal};

/// Arguments of `travd serve`; each also from the environment.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Directory of the embedded store.
    #[arg(long, env = "TRAVD_DATA_DIR", default_value = "travd-data")]
    pub data_dir: PathBuf,
    /// REST listen address.
    #[arg(long, env = "TRAVD_HTTP", default_value = "127.0.0.1:8080")]
    pub http: SocketAddr,
    /// gRPC listen address.
    #[arg(long, env = "TRAVD_GRPC", default_value = "127.0.0.1:50051")]
    pub grpc: SocketAddr,
    /// Load the bundled demo library into an empty store.
    #[arg(long, env = "TRAVD_DEMO")]
    pub demo: bool,
    /// Log format: pretty or json.
    #[arg(long, env = "TRAVD_LOG_FORMAT", default_value = "pretty", value_parser = ["pretty", "json"])]
    pub log_format: String,
}

/// Serves until ctrl-c or SIGTERM.
pub fn run(args: &ServeArgs) -> Result<String, CliError> {
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    let builder = tracing_subscriber::fmt().with_env_filter(filter);
    // A second init (tests running the CLI in-process) is harmless: ignore it.
    let _ = if args.log_format == "json" {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
    let config = ServeConfig {
        data_dir: args.data_dir.clone(),
        http: args.http,
        grpc: args.grpc,
        demo: args.demo,
    };
    let runtime = tokio::runtime::Runtime::new().map_err(|e| CliError::Serve(e.into()))?;
    runtime.block_on(serve_until(&config, shutdown_signal()))?;
    Ok("travd stopped cleanly".into())
}
