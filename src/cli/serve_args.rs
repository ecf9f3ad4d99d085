//! The settings of `travd serve`, defined once: each is a flag, an
//! environment variable (`TRAVD_...`) and a key of the `--config` file
//! (see [`super::settings_file`]). Flag beats environment beats file beats
//! the default shown in `--help`, which comes from the constant the service
//! itself uses.

use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::str::FromStr;
use std::time::Duration;

use clap::builder::{BoolishValueParser, RangedU64ValueParser};
use clap::{Args, ValueEnum};

use crate::api::auth::TokenConfig;
use crate::api::limits;
use crate::service::training::MAX_TARGET_SAMPLES;
use crate::service::training_pool;
use crate::store::location;
use crate::store::sled_store::DEFAULT_CACHE_BYTES;
use travd_engine::hyper::options::{DEFAULT_INDUCING, DEFAULT_SPARSE_THRESHOLD};

/// The embedded store's directory unless one is given.
pub const DEFAULT_DATA_DIR: &str = "travd-data";
/// The REST address unless one is given: loopback only.
pub const DEFAULT_HTTP: SocketAddr = SocketAddr::new(LOOPBACK, 8080);
/// The gRPC address unless one is given: loopback only.
pub const DEFAULT_GRPC: SocketAddr = SocketAddr::new(LOOPBACK, 50051);
/// The operations address unless one is given: loopback only.
pub const DEFAULT_OPS: SocketAddr = SocketAddr::new(LOOPBACK, 9090);
/// The store size past which the service warns, GiB.
pub const DEFAULT_STORE_WARN_GIB: f64 = 8.0;

const LOOPBACK: std::net::IpAddr = std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST);

/// How logs are written (to standard error).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines, coloured on a terminal.
    Pretty,
    /// One JSON object per event, for log collectors.
    Json,
}

/// Arguments of `travd serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// TOML file with any of the settings below, keyed by the flag's name
    /// with underscores (`data_dir = "/var/lib/travd"`), the limits in a
    /// `[limits]` table, and the API tokens (`[[tokens]]` with name, sha256
    /// and scopes).
    #[arg(long, env = "TRAVD_CONFIG")]
    pub config: Option<PathBuf>,
    /// Directory of the embedded store.
    #[arg(long, env = "TRAVD_DATA_DIR", default_value = DEFAULT_DATA_DIR)]
    pub data_dir: PathBuf,
    /// A PostgreSQL database instead of the embedded store, shared by every
    /// replica given the same URL: postgres://user@host:port/db, the password
    /// from PGPASSWORD or the password file (PGPASSFILE, ~/.pgpass)
    /// [default: none, the embedded store in data_dir].
    #[arg(long, env = "TRAVD_STORE", hide_env_values = true)]
    pub store: Option<String>,
    /// Seconds a store call waits for the database before the request
    /// fails with 503 and the service reports itself not ready.
    #[arg(long, env = "TRAVD_STORE_TIMEOUT_S",
          default_value_t = Seconds(location::DEFAULT_STORE_TIMEOUT))]
    pub store_timeout_s: Seconds,
    /// Seconds starting waits for a store it cannot reach, retrying,
    /// before it gives up.
    #[arg(long, env = "TRAVD_STORE_START_WAIT_S",
          default_value_t = Seconds(location::DEFAULT_STORE_START_WAIT))]
    pub store_start_wait_s: Seconds,
    /// REST listen address.
    #[arg(long, env = "TRAVD_HTTP", default_value_t = DEFAULT_HTTP)]
    pub http: SocketAddr,
    /// gRPC listen address.
    #[arg(long, env = "TRAVD_GRPC", default_value_t = DEFAULT_GRPC)]
    pub grpc: SocketAddr,
    /// Operations address: /healthz, /readyz, /metrics, open to all.
    #[arg(long, env = "TRAVD_OPS", default_value_t = DEFAULT_OPS)]
    pub ops: SocketAddr,
    /// Load the bundled demo library into an empty store (never into one
    /// with data).
    #[arg(long, env = "TRAVD_DEMO", num_args = 0..=1, default_value_t = false,
          default_missing_value = "true", value_parser = BoolishValueParser::new())]
    pub demo: bool,
    /// Log format.
    #[arg(long, env = "TRAVD_LOG_FORMAT", value_enum, default_value_t = LogFormat::Pretty)]
    pub log_format: LogFormat,
    /// Also export spans to this OpenTelemetry collector's OTLP/HTTP traces
    /// URL, e.g. http://127.0.0.1:4318/v1/traces [default: none, no export].
    #[arg(long, env = "TRAVD_OTLP_ENDPOINT")]
    pub otlp_endpoint: Option<String>,
    /// Most training jobs at once [default: the number of cores].
    #[arg(long, env = "TRAVD_TRAINING_JOBS", value_parser = at_least(1))]
    pub training_jobs: Option<usize>,
    /// Nice value of the training threads, 0 (as queries) to 19 (lowest).
    #[arg(long, env = "TRAVD_TRAINING_NICE",
          default_value_t = training_pool::DEFAULT_TRAINING_NICE,
          value_parser = clap::value_parser!(i32).range(0..=19))]
    pub training_nice: i32,
    /// Warn when the store passes this many GiB.
    #[arg(long, env = "TRAVD_STORE_WARN_GIB", default_value_t = DEFAULT_STORE_WARN_GIB,
          value_parser = positive_number)]
    pub store_warn_gib: f64,
    /// PEM certificate chain: serve REST and gRPC over TLS (with --tls-key).
    #[arg(long, env = "TRAVD_TLS_CERT")]
    pub tls_cert: Option<PathBuf>,
    /// PEM private key of --tls-cert.
    #[arg(long, env = "TRAVD_TLS_KEY")]
    pub tls_key: Option<PathBuf>,
    /// Reference GPRs of domains with more samples than this are sparse.
    #[arg(long, env = "TRAVD_SPARSE_THRESHOLD", default_value_t = DEFAULT_SPARSE_THRESHOLD)]
    pub sparse_threshold: usize,
    /// Inducing inputs of a sparse reference GPR.
    #[arg(long, env = "TRAVD_INDUCING_POINTS", default_value_t = DEFAULT_INDUCING,
          value_parser = at_least(1))]
    pub inducing_points: usize,
    /// Most recent target samples a mission model is trained on.
    #[arg(long, env = "TRAVD_MAX_TARGET_SAMPLES", default_value_t = MAX_TARGET_SAMPLES,
          value_parser = at_least(2))]
    pub max_target_samples: usize,
    /// The store's page cache in MiB.
    #[arg(long, env = "TRAVD_CACHE_MIB", default_value_t = DEFAULT_CACHE_BYTES >> 20,
          value_parser = clap::value_parser!(u64).range(1..))]
    pub cache_mib: u64,
    /// What one client may hold (in the file: the `[limits]` table).
    #[command(flatten)]
    pub limits: LimitArgs,
    /// API tokens: from the file only, so secrets stay off command lines.
    #[arg(skip)]
    pub tokens: Vec<TokenConfig>,
}

/// Connection, time and queue limits.
#[derive(Debug, Args)]
pub struct LimitArgs {
    /// Most open connections per listener.
    #[arg(long, env = "TRAVD_MAX_CONNECTIONS", default_value_t = limits::DEFAULT_MAX_CONNECTIONS,
          value_parser = at_least(1))]
    pub max_connections: usize,
    /// Seconds a connection has to send a request header (and an idle
    /// HTTP/1 connection stays open).
    #[arg(long, env = "TRAVD_HEADER_TIMEOUT_S",
          default_value_t = Seconds(limits::DEFAULT_HEADER_TIMEOUT))]
    pub header_timeout_s: Seconds,
    /// Seconds one REST request or unary gRPC call may run.
    #[arg(long, env = "TRAVD_CALL_TIMEOUT_S",
          default_value_t = Seconds(limits::DEFAULT_CALL_TIMEOUT))]
    pub call_timeout_s: Seconds,
    /// Seconds a client stream may go without a message.
    #[arg(long, env = "TRAVD_STREAM_IDLE_S",
          default_value_t = Seconds(limits::DEFAULT_STREAM_IDLE))]
    pub stream_idle_s: Seconds,
    /// Seconds shutdown waits for open requests and streams.
    #[arg(long, env = "TRAVD_GRACE_S", default_value_t = Seconds(limits::DEFAULT_GRACE))]
    pub grace_s: Seconds,
    /// Most concurrent HTTP/2 streams per connection.
    #[arg(long, env = "TRAVD_MAX_STREAMS", default_value_t = limits::DEFAULT_MAX_STREAMS,
          value_parser = clap::value_parser!(u32).range(1..))]
    pub max_streams: u32,
    /// Seconds between HTTP/2 keepalive pings, and to wait for the answer.
    #[arg(long, env = "TRAVD_KEEPALIVE_S", default_value_t = Seconds(limits::DEFAULT_KEEPALIVE))]
    pub keepalive_s: Seconds,
    /// Most requests in flight before the service sheds load with 503.
    #[arg(long, env = "TRAVD_MAX_QUEUED", default_value_t = limits::DEFAULT_MAX_QUEUED,
          value_parser = at_least(1))]
    pub max_queued: usize,
}

impl LimitArgs {
    /// The limits in force.
    pub fn limits(&self) -> limits::Limits {
        limits::Limits {
            max_connections: self.max_connections,
            header_timeout: self.header_timeout_s.0,
            call_timeout: self.call_timeout_s.0,
            stream_idle: self.stream_idle_s.0,
            grace: self.grace_s.0,
            max_streams: self.max_streams,
            keepalive: self.keepalive_s.0,
            max_queued: self.max_queued,
        }
    }
}

/// A positive, finite number of seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seconds(pub Duration);

impl FromStr for Seconds {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        positive_number(s).map(|s| Self(Duration::from_secs_f64(s)))
    }
}

impl fmt::Display for Seconds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0.as_secs_f64())
    }
}

/// A positive, finite number.
fn positive_number(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("must be a positive number, not {s:?}")),
    }
}

/// A count of at least `least`.
fn at_least(least: u64) -> RangedU64ValueParser<usize> {
    RangedU64ValueParser::new().range(least..)
}
