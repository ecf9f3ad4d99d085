//! `travd backup` and `travd restore`: a consistent copy of the embedded
//! store taken while the service runs, and a new store made from one.

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::Args;

use super::CliError;
use super::serve_args::DEFAULT_OPS;
use crate::store::backup::{Manifest, write_backup_dir};
use crate::store::sled_store::SledStore;

/// The variable `travd backup` takes an `admin` API token from, when the
/// service has tokens configured.
pub const TOKEN_VARIABLE: &str = "TRAVD_TOKEN";

/// Arguments of `travd backup`.
#[derive(Debug, Args)]
#[command(
    after_help = "With API tokens configured, set TRAVD_TOKEN to a token with the admin scope."
)]
pub struct BackupArgs {
    /// New directory for the backup (made; it must not exist or be empty).
    #[arg(long)]
    pub to: PathBuf,
    /// The running service's operations address, which serves the copy.
    #[arg(long, env = "TRAVD_OPS", default_value_t = DEFAULT_OPS)]
    pub ops: SocketAddr,
    /// Copy the store in this directory instead, while no service runs on it.
    #[arg(long)]
    pub data_dir: Option<PathBuf>,
}

/// Arguments of `travd restore`.
#[derive(Debug, Args)]
pub struct RestoreArgs {
    /// A directory `travd backup` wrote.
    #[arg(long)]
    pub from: PathBuf,
    /// New store directory (it must not exist or be empty); serve it with
    /// `travd serve --data-dir`.
    #[arg(long)]
    pub data_dir: PathBuf,
}

fn store_error(e: crate::store::StoreError) -> CliError {
    CliError::Usage(e.to_string())
}

/// What a backup or restore holds, for the terminal.
fn describe(manifest: &Manifest) -> String {
    format!(
        "{} records in {} trees ({} bytes, schema {}, taken by travd {} at Unix time {:.0})",
        manifest.entries(),
        manifest.trees.len(),
        manifest.bytes,
        manifest.header.schema_version,
        manifest.header.travd_version,
        manifest.header.taken_unix_s
    )
}

/// Runs `travd backup`.
pub fn backup(args: &BackupArgs) -> Result<String, CliError> {
    let manifest = match &args.data_dir {
        Some(dir) => {
            let store = SledStore::open(dir).map_err(store_error)?;
            let (reader, mut writer) = std::io::pipe().map_err(|source| CliError::Write {
                path: args.to.display().to_string(),
                source,
            })?;
            let taking = std::thread::spawn(move || store.snapshot(&mut writer));
            let written = write_backup_dir(&args.to, reader);
            let taken = taking
                .join()
                .map_err(|_| CliError::Usage("the snapshot thread panicked".into()))?;
            // A backup directory refused (not empty, say) ends the reading,
            // which the snapshot then meets as a broken pipe: the refusal is
            // the reason to tell.
            let manifest = written.map_err(store_error)?;
            taken.map_err(store_error)?;
            manifest
        }
        None => {
            let url = format!("http://{}/backup", args.ops);
            // The HTTP client is built with TLS support, which needs its
            // provider even for plain HTTP.
            crate::api::tls::install_default_provider();
            let client = reqwest::blocking::Client::builder()
                .timeout(None)
                .build()
                .map_err(|e| CliError::Usage(format!("an HTTP client: {e}")))?;
            let mut request = client.get(&url);
            if let Ok(token) = std::env::var(TOKEN_VARIABLE) {
                request = request.bearer_auth(token.trim());
            }
            let response = request.send().map_err(|e| {
                CliError::Usage(format!(
                    "no answer from {url}: {e} (is travd serve running with --ops {}? \
                     A stopped service's store is copied with --data-dir)",
                    args.ops
                ))
            })?;
            if !response.status().is_success() {
                let status = response.status();
                let body = response.text().unwrap_or_default();
                let detail = serde_json::from_str::<serde_json::Value>(&body)
                    .ok()
                    .and_then(|v| v["detail"].as_str().map(str::to_string))
                    .unwrap_or(body);
                return Err(CliError::Usage(format!(
                    "{url} answered {status}: {detail}"
                )));
            }
            write_backup_dir(&args.to, response).map_err(store_error)?
        }
    };
    Ok(format!(
        "backed up to {}: {}",
        args.to.display(),
        describe(&manifest)
    ))
}

/// Runs `travd restore`.
pub fn restore(args: &RestoreArgs) -> Result<String, CliError> {
    let manifest = SledStore::restore(&args.from, &args.data_dir).map_err(store_error)?;
    Ok(format!(
        "restored {} into {}: {}; serve it with travd serve --data-dir {}",
        args.from.display(),
        args.data_dir.display(),
        describe(&manifest),
        args.data_dir.display()
    ))
}
