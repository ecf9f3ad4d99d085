//! The `travd` command line: argument parsing and dispatch. Each command
//! reads its inputs, calls the engine and prints; no numerics live here.

mod backup;
mod demo;
mod eval;
mod eval_planning;
mod fit;
mod learn;
mod process;
mod serve;
mod serve_args;
mod settings_file;

use std::path::{Path, PathBuf};

use travd_engine::learning::calibrated::LearningMethod;

use clap::{Args, Parser, Subcommand};
use thiserror::Error;

use crate::samples::{Feature, Sample, SampleError, csv::parse_samples};
use travd_engine::base::error::EngineError;

/// travd: traversability prediction by multi-source transfer GP regression.
#[derive(Debug, Parser)]
#[command(name = "travd", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

impl Cli {
    /// Parses `args` (the program's name first). `serve --config FILE`
    /// takes FILE's settings as the defaults of its flags, so a flag or
    /// variable still beats the file.
    pub fn parse_from_args<I, T>(args: I) -> Result<Self, clap::Error>
    where
        I: IntoIterator<Item = T>,
        T: Into<std::ffi::OsString> + Clone,
    {
        use clap::{CommandFactory, FromArgMatches};
        let args: Vec<std::ffi::OsString> = args.into_iter().map(Into::into).collect();
        let first = Self::command().try_get_matches_from(&args)?;
        let file = match first.subcommand() {
            Some((SERVE, serve)) => match serve.get_one::<PathBuf>("config") {
                Some(path) => Some(Self::settings_file(path)?),
                None => None,
            },
            _ => None,
        };
        let mut command = match &file {
            Some(file) => Self::command().mut_subcommand(SERVE, |serve| file.apply(serve)),
            None => Self::command(),
        };
        let matches = command.try_get_matches_from_mut(&args)?;
        let mut cli = Self::from_arg_matches(&matches).map_err(|e| e.format(&mut command))?;
        if let (Command::Serve(serve), Some(file)) = (&mut cli.command, file) {
            serve.tokens = file.tokens;
        }
        Ok(cli)
    }

    /// The settings file at `path`, checked against the serve command.
    fn settings_file(path: &Path) -> Result<settings_file::SettingsFile, clap::Error> {
        use clap::CommandFactory;
        let mut command = Self::command();
        command.build();
        let kind = clap::error::ErrorKind::ValueValidation;
        match command.find_subcommand_mut(SERVE) {
            Some(serve) => {
                settings_file::SettingsFile::read(path, serve).map_err(|e| serve.error(kind, e))
            }
            None => Err(command.error(kind, format!("no {SERVE} command"))),
        }
    }
}

/// The service's subcommand, whose settings a file may hold.
const SERVE: &str = "serve";

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Fit one domain's reference GPR and print its hyperparameters.
    Fit(fit::FitArgs),
    /// Learn an MS-TGPR model for a target domain from source domains.
    Learn(learn::LearnArgs),
    /// Write the synthetic nine-surface demo library.
    DemoData(demo::DemoArgs),
    /// Run the paper's evaluations on a sample library.
    Eval(eval::EvalArgs),
    /// Run the service: REST and gRPC APIs over an embedded sled store or
    /// PostgreSQL, with background retraining.
    // Boxed: its settings are many times the other commands' size.
    Serve(Box<serve_args::ServeArgs>),
    /// Turn a raw rover log (JSON lines) into samples (CSV).
    Process(process::ProcessArgs),
    /// Copy the embedded store, consistently, while the service runs.
    Backup(backup::BackupArgs),
    /// Make a new embedded store from a backup.
    Restore(backup::RestoreArgs),
    /// Print the SHA-256 of an API token, for the config file's `sha256`.
    HashToken {
        /// The token (read from standard input when absent, so it stays out
        /// of the shell history).
        token: Option<String>,
    },
}

/// Parses a learning method name for clap.
pub fn parse_learning(s: &str) -> Result<LearningMethod, String> {
    LearningMethod::parse(s).ok_or_else(|| {
        let names: Vec<&str> = LearningMethod::ALL.iter().map(|m| m.name()).collect();
        format!("unknown learning method {s:?}; one of {}", names.join(", "))
    })
}

/// Parses a kernel name for clap and for `--kernel`.
pub fn parse_kernel(s: &str) -> Result<travd_engine::kernels::kernel::KernelKind, String> {
    travd_engine::kernels::kernel::KernelKind::parse(s)
        .ok_or_else(|| format!("unknown kernel {s:?} (known: se, linear, linear_se)"))
}

/// Options shared by the commands that read a sample CSV.
#[derive(Debug, Args)]
pub struct DataArgs {
    /// Sample CSV (columns domain,pitch_deg,slip,power_w[,roll_deg,roughness_m,anchor,rover,time]).
    #[arg(long)]
    pub csv: PathBuf,
    /// Traversability index: slip or power.
    #[arg(long)]
    pub index: String,
    /// Kernel: se, linear (the paper's for power) or linear_se (a line and
    /// a smooth departure from it; default: se for slip, linear_se for
    /// power).
    #[arg(long)]
    pub kernel: Option<String>,
    /// Input features, comma separated.
    #[arg(long, default_value = "pitch_deg", value_delimiter = ',')]
    pub features: Vec<String>,
    /// Random restarts of each reference GPR fit.
    #[arg(long, default_value_t = 10)]
    pub restarts: usize,
    /// Seed of every random search.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Include the exact training sets in the output.
    #[arg(long)]
    pub with_data: bool,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// When a source is fitted sparse.
    #[command(flatten)]
    pub sparse: SparseArgs,
}

/// Where the exact path ends and the sparse one (method.md §9) begins.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct SparseArgs {
    /// Training sets with more samples than this are fitted as sparse GPs.
    #[arg(long, default_value_t = travd_engine::hyper::options::DEFAULT_SPARSE_THRESHOLD)]
    pub sparse_threshold: usize,
    /// Inducing inputs of a sparse squared-exponential source.
    #[arg(long, alias = "inducing", default_value_t = travd_engine::hyper::options::DEFAULT_INDUCING)]
    pub inducing_points: usize,
}

impl SparseArgs {
    /// The engine's options for these flags.
    pub fn options(&self) -> travd_engine::hyper::options::SparseOptions {
        travd_engine::hyper::options::SparseOptions {
            threshold: self.sparse_threshold,
            inducing: self.inducing_points,
            ..Default::default()
        }
    }
}

/// Why a command failed.
#[derive(Debug, Error)]
pub enum CliError {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error("cannot draw {name}: {reason}")]
    Figure {
        /// The figure file.
        name: String,
        /// What failed.
        reason: String,
    },
    /// Bad samples.
    #[error("{path}: {source}")]
    Samples {
        /// The file.
        path: String,
        /// What was wrong.
        source: SampleError,
    },
    /// The engine refused.
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// An evaluation could not run.
    #[error(transparent)]
    Evaluation(#[from] crate::evaluation::EvaluationError),
    /// Selection of samples failed.
    #[error(transparent)]
    Selection(#[from] SampleError),
    /// The service failed.
    #[error(transparent)]
    Serve(#[from] crate::app::AppError),
    /// The in-process service refused a step of an evaluation.
    #[error(transparent)]
    Service(#[from] crate::service::ServiceError),
    /// A log or vehicle profile cannot be processed.
    #[error(transparent)]
    Processing(#[from] crate::processing::ProcessingError),
    /// An argument is wrong.
    #[error("{0}")]
    Usage(String),
}

impl Cli {
    /// Whether the command is the long-running service (the others run
    /// once and exit), which decides how the allocator is tuned.
    pub fn runs_the_service(&self) -> bool {
        matches!(self.command, Command::Serve(_))
    }
}

/// Runs a parsed command line, returning what to print on stdout.
pub fn run(cli: Cli) -> Result<String, CliError> {
    match cli.command {
        Command::Fit(args) => fit::run(&args),
        Command::Learn(args) => learn::run(&args),
        Command::DemoData(args) => demo::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Serve(args) => serve::run(&args),
        Command::Process(args) => process::run(&args),
        Command::Backup(args) => backup::backup(&args),
        Command::Restore(args) => backup::restore(&args),
        Command::HashToken { token } => {
            let token = match token {
                Some(t) => t,
                None => {
                    let mut line = String::new();
                    std::io::stdin()
                        .read_line(&mut line)
                        .map_err(|e| CliError::Usage(format!("reading the token: {e}")))?;
                    line.trim().to_string()
                }
            };
            if token.is_empty() {
                return Err(CliError::Usage("the token is empty".into()));
            }
            Ok(crate::api::auth::hash_token(&token))
        }
    }
}

fn read_samples(path: &Path) -> Result<Vec<Sample>, CliError> {
    let text = std::fs::read_to_string(path).map_err(|source| CliError::Read {
        path: path.display().to_string(),
        source,
    })?;
    let samples = parse_samples(&text).map_err(|source| CliError::Samples {
        path: path.display().to_string(),
        source,
    })?;
    // A file read here mixes domains: each row must say which it is.
    if let Some(i) = samples.iter().position(|s| s.domain.trim().is_empty()) {
        return Err(CliError::Samples {
            path: path.display().to_string(),
            source: SampleError::Invalid(format!(
                "sample {i} has no domain (the file needs a domain column)"
            )),
        });
    }
    Ok(samples)
}

impl DataArgs {
    fn features(&self) -> Result<Vec<Feature>, CliError> {
        Ok(self
            .features
            .iter()
            .map(|f| Feature::parse(f))
            .collect::<Result<_, _>>()?)
    }

    fn index(&self) -> Result<crate::samples::Index, CliError> {
        Ok(crate::samples::Index::parse(&self.index)?)
    }

    fn kernel(&self) -> Result<travd_engine::kernels::kernel::KernelKind, CliError> {
        match &self.kernel {
            None => Ok(self.index()?.default_kernel()),
            Some(k) => parse_kernel(k).map_err(CliError::Usage),
        }
    }

    fn fit_options(&self) -> travd_engine::hyper::options::FitOptions {
        travd_engine::hyper::options::FitOptions {
            restarts: self.restarts,
            seed: self.seed,
            sparse: self.sparse.options(),
            ..Default::default()
        }
    }
}

fn to_json<T: serde::Serialize>(value: &T) -> String {
    // Serialising our own plain structs cannot fail.
    serde_json::to_string_pretty(value).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}
