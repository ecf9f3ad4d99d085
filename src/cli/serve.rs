//! `travd serve`: the long-running service. Settings come from a TOML file,
//! the environment and flags, each overriding the one before.

use std::io::IsTerminal;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use clap::{Args, ValueEnum};
use serde::Deserialize;

use super::CliError;
use crate::api::limits::Limits;
use crate::api::tls::TlsFiles;
use crate::app::{Capacity, ServeConfig, serve_until, shutdown_signal};
use crate::service::ServiceSettings;
use crate::service::training_pool;
use crate::store::location::StoreLocation;
use crate::store::sled_store::DEFAULT_CACHE_BYTES;
use crate::trace_export::TraceExport;
use travd_engine::hyper::options::SparseOptions;

/// How logs are written (to standard error).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogFormat {
    /// Human-readable lines, coloured on a terminal.
    Pretty,
    /// One JSON object per event, for log collectors.
    Json,
}

/// Arguments of `travd serve`; each also from the environment (`TRAVD_...`)
/// and from the `--config` file. Flag beats environment beats file.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// TOML file with any of the settings below (keys as the flags, with
    /// underscores: data_dir, store, http, grpc, ops, demo, log_format,
    /// otlp_endpoint, training_jobs, training_nice, store_warn_gib, tls_cert,
    /// tls_key, sparse_threshold, inducing_points, max_target_samples, cache_mib) and the API tokens
    /// ([[tokens]] name, sha256, scopes).
    #[arg(long, env = "TRAVD_CONFIG")]
    pub config: Option<PathBuf>,
    /// Directory of the embedded store [default: travd-data].
    #[arg(long, env = "TRAVD_DATA_DIR")]
    pub data_dir: Option<PathBuf>,
    /// A PostgreSQL database instead of the embedded store, shared by every
    /// replica given the same URL: postgres://user:password@host:port/db
    /// [default: unset, the embedded store in data_dir].
    #[arg(long, env = "TRAVD_STORE", hide_env_values = true)]
    pub store: Option<String>,
    /// REST listen address [default: 127.0.0.1:8080].
    #[arg(long, env = "TRAVD_HTTP")]
    pub http: Option<SocketAddr>,
    /// gRPC listen address [default: 127.0.0.1:50051].
    #[arg(long, env = "TRAVD_GRPC")]
    pub grpc: Option<SocketAddr>,
    /// Load the bundled demo library into an empty store (never into one
    /// with data).
    #[arg(long, env = "TRAVD_DEMO", num_args = 0..=1, default_missing_value = "true",
          value_parser = clap::builder::BoolishValueParser::new())]
    pub demo: Option<bool>,
    /// Log format [default: pretty].
    #[arg(long, env = "TRAVD_LOG_FORMAT", value_enum)]
    pub log_format: Option<LogFormat>,
    /// Also export spans to this OpenTelemetry collector's OTLP/HTTP traces
    /// URL, e.g. http://127.0.0.1:4318/v1/traces [default: off].
    #[arg(long, env = "TRAVD_OTLP_ENDPOINT")]
    pub otlp_endpoint: Option<String>,
    /// Most training jobs at once [default: the number of cores].
    #[arg(long, env = "TRAVD_TRAINING_JOBS")]
    pub training_jobs: Option<usize>,
    /// Nice value of the training threads, 0 (as queries) to 19 (lowest)
    /// [default: 10].
    #[arg(long, env = "TRAVD_TRAINING_NICE")]
    pub training_nice: Option<i32>,
    /// Operations address: /healthz, /readyz, /metrics, open to all
    /// [default: 127.0.0.1:9090].
    #[arg(long, env = "TRAVD_OPS")]
    pub ops: Option<SocketAddr>,
    /// Warn when the store passes this many GiB [default: 8].
    #[arg(long, env = "TRAVD_STORE_WARN_GIB")]
    pub store_warn_gib: Option<f64>,
    /// PEM certificate chain: serve REST and gRPC over TLS (with --tls-key).
    #[arg(long, env = "TRAVD_TLS_CERT")]
    pub tls_cert: Option<PathBuf>,
    /// PEM private key of --tls-cert.
    #[arg(long, env = "TRAVD_TLS_KEY")]
    pub tls_key: Option<PathBuf>,
    /// Reference GPRs of domains with more samples than this are sparse
    /// [default: 500].
    #[arg(long, env = "TRAVD_SPARSE_THRESHOLD")]
    pub sparse_threshold: Option<usize>,
    /// Inducing inputs of a sparse reference GPR [default: 128].
    #[arg(long, env = "TRAVD_INDUCING_POINTS")]
    pub inducing_points: Option<usize>,
    /// Most recent target samples a mission model is trained on [default: 400].
    #[arg(long, env = "TRAVD_MAX_TARGET_SAMPLES")]
    pub max_target_samples: Option<usize>,
    /// The store's page cache in MiB [default: 64].
    #[arg(long, env = "TRAVD_CACHE_MIB")]
    pub cache_mib: Option<u64>,
    /// What one client may hold (in a file: the `[limits]` table).
    #[command(flatten)]
    pub limits: LimitSettings,
}

/// Connection, time and queue limits; defaults in [`crate::api::limits`].
#[derive(Debug, Default, Args, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LimitSettings {
    /// Most open connections per listener [default: 1024].
    #[arg(long, env = "TRAVD_MAX_CONNECTIONS")]
    pub max_connections: Option<usize>,
    /// Seconds a connection has to send a request header (and an idle
    /// HTTP/1 connection stays open) [default: 20].
    #[arg(long, env = "TRAVD_HEADER_TIMEOUT_S")]
    pub header_timeout_s: Option<f64>,
    /// Seconds one REST request or unary gRPC call may run [default: 60].
    #[arg(long, env = "TRAVD_CALL_TIMEOUT_S")]
    pub call_timeout_s: Option<f64>,
    /// Seconds a client stream may go without a message [default: 300].
    #[arg(long, env = "TRAVD_STREAM_IDLE_S")]
    pub stream_idle_s: Option<f64>,
    /// Seconds shutdown waits for open requests and streams [default: 10].
    #[arg(long, env = "TRAVD_GRACE_S")]
    pub grace_s: Option<f64>,
    /// Most concurrent HTTP/2 streams per connection [default: 128].
    #[arg(long, env = "TRAVD_MAX_STREAMS")]
    pub max_streams: Option<u32>,
    /// Seconds between HTTP/2 keepalive pings, and to wait for the answer
    /// [default: 30].
    #[arg(long, env = "TRAVD_KEEPALIVE_S")]
    pub keepalive_s: Option<f64>,
    /// Most requests in flight before the service sheds load with 503
    /// [default: 512].
    #[arg(long, env = "TRAVD_MAX_QUEUED")]
    pub max_queued: Option<usize>,
}

/// The settings a `--config` file may hold.
#[derive(Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FileSettings {
    /// See [`ServeArgs::data_dir`].
    pub data_dir: Option<PathBuf>,
    /// See [`ServeArgs::store`].
    pub store: Option<String>,
    /// See [`ServeArgs::http`].
    pub http: Option<SocketAddr>,
    /// See [`ServeArgs::grpc`].
    pub grpc: Option<SocketAddr>,
    /// See [`ServeArgs::demo`].
    pub demo: Option<bool>,
    /// See [`ServeArgs::log_format`].
    pub log_format: Option<LogFormat>,
    /// See [`ServeArgs::otlp_endpoint`].
    pub otlp_endpoint: Option<String>,
    /// See [`ServeArgs::training_jobs`].
    pub training_jobs: Option<usize>,
    /// See [`ServeArgs::training_nice`].
    pub training_nice: Option<i32>,
    /// See [`ServeArgs::ops`].
    pub ops: Option<SocketAddr>,
    /// See [`ServeArgs::store_warn_gib`].
    pub store_warn_gib: Option<f64>,
    /// See [`ServeArgs::tls_cert`].
    pub tls_cert: Option<PathBuf>,
    /// See [`ServeArgs::tls_key`].
    pub tls_key: Option<PathBuf>,
    /// See [`ServeArgs::sparse_threshold`].
    pub sparse_threshold: Option<usize>,
    /// See [`ServeArgs::inducing_points`].
    pub inducing_points: Option<usize>,
    /// See [`ServeArgs::max_target_samples`].
    pub max_target_samples: Option<usize>,
    /// See [`ServeArgs::cache_mib`].
    pub cache_mib: Option<u64>,
    /// See [`LimitSettings`].
    #[serde(default)]
    pub limits: LimitSettings,
    /// API tokens (file only: secrets do not go on command lines).
    #[serde(default)]
    pub tokens: Vec<crate::api::auth::TokenConfig>,
}

impl FileSettings {
    /// Reads and checks a TOML settings file.
    pub fn read(path: &Path) -> Result<Self, CliError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| CliError::Usage(format!("reading config {}: {e}", path.display())))?;
        toml::from_str(&text)
            .map_err(|e| CliError::Usage(format!("config {}: {e}", path.display())))
    }
}

/// The effective settings: flag or environment, else file, else default.
pub fn resolve(args: &ServeArgs) -> Result<(ServeConfig, Logging), CliError> {
    let file = match &args.config {
        Some(path) => FileSettings::read(path)?,
        None => FileSettings::default(),
    };
    let capacity = capacity(args, &file)?;
    let limits = limits(args, &file)?;
    let training_jobs = args
        .training_jobs
        .or(file.training_jobs)
        .unwrap_or_else(training_pool::default_jobs);
    if training_jobs == 0 {
        return Err(CliError::Usage("training_jobs must be at least 1".into()));
    }
    let training_nice = args
        .training_nice
        .or(file.training_nice)
        .unwrap_or(training_pool::DEFAULT_TRAINING_NICE);
    if !(0..=19).contains(&training_nice) {
        return Err(CliError::Usage(format!(
            "training_nice must be 0 to 19, got {training_nice}"
        )));
    }
    let tls = match (
        args.tls_cert.clone().or(file.tls_cert),
        args.tls_key.clone().or(file.tls_key),
    ) {
        (Some(cert), Some(key)) => Some(TlsFiles { cert, key }),
        (None, None) => None,
        (Some(_), None) | (None, Some(_)) => {
            return Err(CliError::Usage(
                "TLS needs both tls_cert and tls_key (or neither, for plaintext)".into(),
            ));
        }
    };
    let store = StoreLocation::parse(
        args.store.as_deref().or(file.store.as_deref()),
        args.data_dir
            .clone()
            .or(file.data_dir)
            .unwrap_or_else(|| PathBuf::from("travd-data")),
    )
    .map_err(CliError::Usage)?;
    let config = ServeConfig {
        store,
        http: args
            .http
            .or(file.http)
            .unwrap_or_else(|| SocketAddr::from(([127, 0, 0, 1], 8080))),
        grpc: args
            .grpc
            .or(file.grpc)
            .unwrap_or_else(|| SocketAddr::from(([127, 0, 0, 1], 50051))),
        demo: args.demo.or(file.demo).unwrap_or(false),
        training: training_pool::TrainingPolicy {
            jobs: training_jobs,
            nice: training_nice,
        },
        ops: args
            .ops
            .or(file.ops)
            .unwrap_or_else(|| SocketAddr::from(([127, 0, 0, 1], 9090))),
        tokens: file.tokens,
        store_warn_bytes: (args.store_warn_gib.or(file.store_warn_gib).unwrap_or(8.0)
            * (1u64 << 30) as f64) as u64,
        tls,
        capacity,
        limits,
    };
    let logging = Logging {
        format: args
            .log_format
            .or(file.log_format)
            .unwrap_or(LogFormat::Pretty),
        otlp_endpoint: args.otlp_endpoint.clone().or(file.otlp_endpoint),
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

/// The size settings: flag or environment, else file, else default.
fn capacity(args: &ServeArgs, file: &FileSettings) -> Result<Capacity, CliError> {
    let defaults = ServiceSettings::default();
    let sparse = SparseOptions {
        threshold: args
            .sparse_threshold
            .or(file.sparse_threshold)
            .unwrap_or(defaults.sparse.threshold),
        inducing: args
            .inducing_points
            .or(file.inducing_points)
            .unwrap_or(defaults.sparse.inducing),
        ..defaults.sparse
    };
    let max_target_samples = args
        .max_target_samples
        .or(file.max_target_samples)
        .unwrap_or(defaults.max_target_samples);
    if sparse.inducing == 0 || max_target_samples < 2 {
        return Err(CliError::Usage(
            "inducing_points must be at least 1 and max_target_samples at least 2".into(),
        ));
    }
    let cache_mib = args
        .cache_mib
        .or(file.cache_mib)
        .unwrap_or(DEFAULT_CACHE_BYTES >> 20);
    if cache_mib == 0 {
        return Err(CliError::Usage("cache_mib must be at least 1".into()));
    }
    Ok(Capacity {
        settings: ServiceSettings {
            sparse,
            max_target_samples,
        },
        cache_bytes: cache_mib << 20,
    })
}

/// Seconds from a flag or file as a duration: positive and finite.
fn seconds(
    name: &str,
    flag: Option<f64>,
    file: Option<f64>,
    default: Duration,
) -> Result<Duration, CliError> {
    match flag.or(file) {
        None => Ok(default),
        Some(s) if s.is_finite() && s > 0.0 => Ok(Duration::from_secs_f64(s)),
        Some(s) => Err(CliError::Usage(format!(
            "{name} must be a positive number of seconds, not {s}"
        ))),
    }
}

/// A count from a flag or file: at least 1.
fn count<T: Copy + PartialOrd + From<u8>>(
    name: &str,
    flag: Option<T>,
    file: Option<T>,
    default: T,
) -> Result<T, CliError> {
    let value = flag.or(file).unwrap_or(default);
    if value < T::from(1) {
        return Err(CliError::Usage(format!("{name} must be at least 1")));
    }
    Ok(value)
}

/// The limits: flag or environment, else the file's `[limits]`, else default.
fn limits(args: &ServeArgs, file: &FileSettings) -> Result<Limits, CliError> {
    let (a, f, d) = (&args.limits, &file.limits, Limits::default());
    Ok(Limits {
        max_connections: count(
            "max_connections",
            a.max_connections,
            f.max_connections,
            d.max_connections,
        )?,
        header_timeout: seconds(
            "header_timeout_s",
            a.header_timeout_s,
            f.header_timeout_s,
            d.header_timeout,
        )?,
        call_timeout: seconds(
            "call_timeout_s",
            a.call_timeout_s,
            f.call_timeout_s,
            d.call_timeout,
        )?,
        stream_idle: seconds(
            "stream_idle_s",
            a.stream_idle_s,
            f.stream_idle_s,
            d.stream_idle,
        )?,
        grace: seconds("grace_s", a.grace_s, f.grace_s, d.grace)?,
        max_streams: count("max_streams", a.max_streams, f.max_streams, d.max_streams)?,
        keepalive: seconds("keepalive_s", a.keepalive_s, f.keepalive_s, d.keepalive)?,
        max_queued: count("max_queued", a.max_queued, f.max_queued, d.max_queued)?,
    })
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
    use clap::Parser;

    #[derive(Parser)]
    struct Wrapper {
        #[command(flatten)]
        serve: ServeArgs,
    }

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

    #[test]
    fn flags_override_the_file_and_the_file_overrides_defaults() {
        let path = config_file(
            "merge",
            "data_dir = \"/srv/travd\"\nhttp = \"0.0.0.0:9000\"\ndemo = true\nlog_format = \"json\"\ntraining_jobs = 3\n",
        );
        let args = Wrapper::parse_from([
            "x",
            "--config",
            path.to_str().unwrap(),
            "--http",
            "127.0.0.1:7000",
        ])
        .serve;
        let (config, logging) = resolve(&args).unwrap();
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
        let args =
            Wrapper::parse_from(["x", "--config", path.to_str().unwrap(), "--demo", "false"]).serve;
        assert!(!resolve(&args).unwrap().0.demo);
    }

    #[test]
    fn training_nice_defaults_to_ten_and_is_refused_out_of_range() {
        let path = config_file("nice", "training_nice = 19\n");
        let args = Wrapper::parse_from(["x", "--config", path.to_str().unwrap()]).serve;
        assert_eq!(resolve(&args).unwrap().0.training.nice, 19);
        let args = Wrapper::parse_from(["x"]).serve;
        assert_eq!(resolve(&args).unwrap().0.training.nice, 10);
        let args = Wrapper::parse_from(["x", "--training-nice", "20"]).serve;
        let Err(CliError::Usage(message)) = resolve(&args) else {
            panic!("a nice value of 20 is refused");
        };
        assert!(
            message.contains("training_nice must be 0 to 19"),
            "{message}"
        );
    }

    #[test]
    fn tls_takes_both_files_from_anywhere_and_refuses_one_alone() {
        let path = config_file("tls", "tls_cert = \"/etc/travd/cert.pem\"\n");
        let args = Wrapper::parse_from(["x", "--config", path.to_str().unwrap()]).serve;
        let e = resolve(&args).unwrap_err().to_string();
        assert!(e.contains("tls_key"), "{e}");
        let args = Wrapper::parse_from([
            "x",
            "--config",
            path.to_str().unwrap(),
            "--tls-key",
            "/run/secrets/key.pem",
        ])
        .serve;
        let tls = resolve(&args).unwrap().0.tls.unwrap();
        assert_eq!(tls.cert, PathBuf::from("/etc/travd/cert.pem"));
        assert_eq!(tls.key, PathBuf::from("/run/secrets/key.pem"));
        let args = Wrapper::parse_from(["x"]).serve;
        assert_eq!(resolve(&args).unwrap().0.tls, None);
    }

    #[test]
    fn limits_come_from_flags_then_the_limits_table_then_defaults() {
        let path = config_file(
            "limits",
            "[limits]\nmax_connections = 50\nheader_timeout_s = 2.5\n",
        );
        let args = Wrapper::parse_from([
            "x",
            "--config",
            path.to_str().unwrap(),
            "--max-connections",
            "7",
        ])
        .serve;
        let limits = resolve(&args).unwrap().0.limits;
        assert_eq!(limits.max_connections, 7, "flag wins");
        assert_eq!(limits.header_timeout, Duration::from_millis(2500));
        assert_eq!(limits.grace, crate::api::limits::DEFAULT_GRACE);
        for bad in [["--grace-s", "0"], ["--max-queued", "0"]] {
            let args = Wrapper::parse_from(["x", bad[0], bad[1]]).serve;
            let e = resolve(&args).unwrap_err().to_string();
            assert!(e.contains(&bad[0][2..].replace('-', "_")), "{e}");
        }
    }

    #[test]
    fn a_misspelt_setting_is_refused_by_name() {
        let path = config_file("typo", "data_directory = \"/x\"\n");
        let args = Wrapper::parse_from(["x", "--config", path.to_str().unwrap()]).serve;
        let e = resolve(&args).unwrap_err().to_string();
        assert!(e.contains("data_directory"), "{e}");
    }
}
