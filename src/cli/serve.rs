//! `travd serve`: the long-running service, run with the settings of
//! [`super::serve_args`].

use std::io::IsTerminal;

use super::CliError;
use super::serve_args::{LogFormat, ServeArgs};
use crate::api::tls::TlsFiles;
use crate::app::{Capacity, ServeConfig, serve_until, shutdown_signal};
use crate::service::ServiceSettings;
use crate::service::training_pool;
use crate::store::location::StoreLocation;
use crate::trace_export::TraceExport;
use travd_engine::hyper::options::SparseOptions;

/// The effective settings of `args`.
pub fn resolve(args: &ServeArgs) -> Result<(ServeConfig, Logging), CliError> {
    let tls = match (args.tls_cert.clone(), args.tls_key.clone()) {
        (Some(cert), Some(key)) => Some(TlsFiles { cert, key }),
        (None, None) => None,
        (Some(_), None) | (None, Some(_)) => {
            return Err(CliError::Usage(
                "TLS needs both tls_cert and tls_key (or neither, for plaintext)".into(),
            ));
        }
    };
    let store = StoreLocation::parse(args.store.as_deref(), args.data_dir.clone())
        .map_err(CliError::Usage)?;
    let config = ServeConfig {
        store,
        store_timeout: args.store_timeout_s.0,
        store_start_wait: args.store_start_wait_s.0,
        http: args.http,
        grpc: args.grpc,
        demo: args.demo,
        training: training_pool::TrainingPolicy {
            jobs: args
                .training_jobs
                .unwrap_or_else(training_pool::default_jobs),
            nice: args.training_nice,
        },
        ops: args.ops,
        tokens: args.tokens.clone(),
        store_warn_bytes: (args.store_warn_gib * (1u64 << 30) as f64) as u64,
        tls,
        capacity: Capacity {
            settings: ServiceSettings {
                sparse: SparseOptions {
                    threshold: args.sparse_threshold,
                    inducing: args.inducing_points,
                    ..SparseOptions::default()
                },
                max_target_samples: args.max_target_samples,
            },
            cache_bytes: args.cache_mib << 20,
        },
        limits: args.limits.limits(),
    };
    let logging = Logging {
        format: args.log_format,
        otlp_endpoint: args.otlp_endpoint.clone(),
    };
    Ok((config, logging))
}

/// Where the log and the spans go.
#[derive(Debug, Clone, PartialEq)]
pub struct Logging {
    /// The log's format on stderr.
    pub format: LogFormat,
    /// The OTLP traces URL spans are exported to, if any.
    pub otlp_endpoint: Option<String>,
}

/// The log on stderr and, when asked, the span export; the export runs
/// while the returned value lives.
fn init_logging(logging: &Logging) -> Result<Option<TraceExport>, CliError> {
    use tracing_subscriber::Layer as _;
    use tracing_subscriber::layer::SubscriberExt as _;
    use tracing_subscriber::util::SubscriberInitExt as _;
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    // Built before the runtime: its HTTP client keeps a runtime of its own.
    let export = logging
        .otlp_endpoint
        .as_deref()
        .map(TraceExport::start)
        .transpose()
        .map_err(|e| CliError::Usage(e.to_string()))?;
    // RUST_LOG filters the log; the export has its own filter.
    let spans = export.as_ref().map(TraceExport::layer);
    let registry = tracing_subscriber::registry().with(spans);
    let log = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal());
    // A second init (tests running the CLI in-process) is harmless: ignore it.
    let _ = match logging.format {
        LogFormat::Json => registry.with(log.json().with_filter(filter)).try_init(),
        LogFormat::Pretty => registry.with(log.with_filter(filter)).try_init(),
    };
    if let Some(endpoint) = &logging.otlp_endpoint {
        tracing::info!(%endpoint, "exporting spans over OTLP");
    }
    Ok(export)
}

/// Serves until ctrl-c or SIGTERM.
pub fn run(args: &ServeArgs) -> Result<String, CliError> {
    let (config, logging) = resolve(args)?;
    let _export = init_logging(&logging)?;
    let runtime = tokio::runtime::Runtime::new().map_err(|e| CliError::Serve(e.into()))?;
    runtime.block_on(serve_until(&config, shutdown_signal()))?;
    Ok("travd stopped cleanly".into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::{Cli, Command};
    use std::path::PathBuf;
    use std::time::Duration;

    /// `text` in a temporary file, removed when dropped.
    fn config_file(tag: &str, text: &str) -> tempfile::TempPath {
        let file = tempfile::Builder::new()
            .prefix(&format!("travd-config-{tag}-"))
            .suffix(".toml")
            .tempfile()
            .expect("creates a temporary file");
        std::fs::write(file.path(), text).expect("writes the temporary file");
        file.into_temp_path()
    }

    /// `travd serve ARGS...` as parsed, or the parse error's text.
    fn serve(args: &[&str]) -> Result<ServeArgs, String> {
        let argv = ["travd", "serve"].iter().chain(args);
        match Cli::parse_from_args(argv)
            .map_err(|e| e.to_string())?
            .command
        {
            Command::Serve(args) => Ok(*args),
            other => panic!("parsed as {other:?}"),
        }
    }

    /// The settings of `travd serve ARGS...`, or the error's text.
    fn settings(args: &[&str]) -> Result<(ServeConfig, Logging), String> {
        resolve(&serve(args)?).map_err(|e| e.to_string())
    }

    #[test]
    fn flags_override_the_file_and_the_file_overrides_defaults() {
        let path = config_file(
            "merge",
            "data_dir = \"/srv/travd\"\nhttp = \"0.0.0.0:9000\"\ndemo = true\nlog_format = \"json\"\ntraining_jobs = 3\n",
        );
        let file = path.to_str().unwrap();
        let (config, logging) = settings(&["--config", file, "--http", "127.0.0.1:7000"]).unwrap();
        assert_eq!(
            config.store,
            StoreLocation::Embedded(PathBuf::from("/srv/travd"))
        );
        assert_eq!(config.http, "127.0.0.1:7000".parse().unwrap(), "flag wins");
        assert_eq!(config.grpc, "127.0.0.1:50051".parse().unwrap(), "default");
        assert!(config.demo);
        assert_eq!((logging.format, config.training.jobs), (LogFormat::Json, 3));
        assert_eq!(
            logging.otlp_endpoint, None,
            "the span export is off by default"
        );
        assert!(
            !settings(&["--config", file, "--demo", "false"])
                .unwrap()
                .0
                .demo
        );
    }

    #[test]
    fn defaults_are_the_constants_the_service_uses() {
        let (config, logging) = settings(&[]).unwrap();
        assert_eq!(
            config.store,
            StoreLocation::Embedded(PathBuf::from("travd-data"))
        );
        assert_eq!(config.ops, "127.0.0.1:9090".parse().unwrap());
        assert_eq!(config.training.jobs, training_pool::default_jobs());
        assert_eq!(config.store_warn_bytes, 8 << 30);
        assert_eq!(config.capacity.settings, ServiceSettings::default());
        assert_eq!(config.capacity.cache_bytes, 64 << 20);
        assert_eq!(config.limits, crate::api::limits::Limits::default());
        assert_eq!(config.tokens.len(), 0);
        assert_eq!(logging.format, LogFormat::Pretty);
    }

    #[test]
    fn help_shows_each_default() {
        let help = Cli::parse_from_args(["travd", "serve", "--help"])
            .unwrap_err()
            .to_string();
        for shown in [
            "[default: travd-data]",
            "[default: 127.0.0.1:8080]",
            "[default: 10]",
            "[default: 500]",
            "[default: 128]",
            "[default: 64]",
            "[default: 1024]",
            "[default: 20]",
        ] {
            assert!(help.contains(shown), "{shown} missing from:\n{help}");
        }
        assert!(!help.contains("TRAVD_STORE="), "the store URL is hidden");
    }

    #[test]
    fn training_nice_defaults_to_ten_and_is_refused_out_of_range() {
        let path = config_file("nice", "training_nice = 19\n");
        let file = path.to_str().unwrap();
        assert_eq!(settings(&["--config", file]).unwrap().0.training.nice, 19);
        assert_eq!(settings(&[]).unwrap().0.training.nice, 10);
        let e = settings(&["--training-nice", "20"]).unwrap_err();
        assert!(e.contains("--training-nice"), "{e}");
        let path = config_file("nice-file", "training_nice = 20\n");
        let e = settings(&["--config", path.to_str().unwrap()]).unwrap_err();
        assert!(e.contains("training_nice = \"20\" is not valid"), "{e}");
    }

    #[test]
    fn tls_takes_both_files_from_anywhere_and_refuses_one_alone() {
        let path = config_file("tls", "tls_cert = \"/etc/travd/cert.pem\"\n");
        let file = path.to_str().unwrap();
        let e = settings(&["--config", file]).unwrap_err();
        assert!(e.contains("tls_key"), "{e}");
        let tls = settings(&["--config", file, "--tls-key", "/run/secrets/key.pem"])
            .unwrap()
            .0
            .tls
            .unwrap();
        assert_eq!(tls.cert, PathBuf::from("/etc/travd/cert.pem"));
        assert_eq!(tls.key, PathBuf::from("/run/secrets/key.pem"));
        assert_eq!(settings(&[]).unwrap().0.tls, None);
    }

    #[test]
    fn limits_come_from_flags_then_the_limits_table_then_defaults() {
        let path = config_file(
            "limits",
            "[limits]\nmax_connections = 50\nheader_timeout_s = 2.5\n",
        );
        let file = path.to_str().unwrap();
        let limits = settings(&["--config", file, "--max-connections", "7"])
            .unwrap()
            .0
            .limits;
        assert_eq!(limits.max_connections, 7, "flag wins");
        assert_eq!(limits.header_timeout, Duration::from_millis(2500));
        assert_eq!(limits.grace, crate::api::limits::DEFAULT_GRACE);
        for bad in [["--grace-s", "0"], ["--max-queued", "0"]] {
            let e = settings(&bad).unwrap_err();
            assert!(e.contains(bad[0]), "{e}");
        }
    }

    #[test]
    fn a_misspelt_or_misplaced_setting_is_refused_by_name() {
        for (text, named) in [
            (
                "data_directory = \"/x\"\n",
                "unknown setting data_directory",
            ),
            ("max_connections = 5\n", "unknown setting max_connections"),
            (
                "[limits]\nhttp = \"0.0.0.0:1\"\n",
                "unknown setting [limits] http",
            ),
            ("config = \"other.toml\"\n", "unknown setting config"),
            ("http = [1, 2]\n", "http must be a single value"),
            ("cache_mib = 0\n", "cache_mib = \"0\" is not valid"),
        ] {
            let path = config_file("typo", text);
            let e = settings(&["--config", path.to_str().unwrap()]).unwrap_err();
            assert!(e.contains(named), "{text:?}: {e}");
        }
    }

    #[test]
    fn tokens_come_from_the_file() {
        let path = config_file(
            "tokens",
            "[[tokens]]\nname = \"ops\"\nsha256 = \"ab\"\nscopes = [\"read\"]\n",
        );
        let tokens = settings(&["--config", path.to_str().unwrap()])
            .unwrap()
            .0
            .tokens;
        assert_eq!(tokens.len(), 1);
        assert_eq!(
            (tokens[0].name.as_str(), tokens[0].scopes.clone()),
            ("ops", vec!["read".to_string()])
        );
    }
}
