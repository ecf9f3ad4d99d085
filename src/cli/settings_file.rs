//! The `--config` file of `travd serve`: a TOML table whose keys are the
//! serve flags' names (underscores for dashes), the limits in a `[limits]`
//! table, and the API tokens. Its values become the flags' defaults, so a
//! flag or variable still beats the file, and each value is checked by the
//! flag's own parser: the settings have one definition, in
//! [`super::serve_args`].

use std::path::Path;

use clap::{Args, Command};

use super::serve_args::{LimitArgs, ServeArgs};
use crate::api::auth::TokenConfig;

/// The table holding the limits.
const LIMITS_TABLE: &str = "limits";
/// The file-only list of API tokens.
const TOKENS_KEY: &str = "tokens";
/// The setting that names the file itself.
const CONFIG_KEY: &str = "config";

/// A read and checked settings file.
#[derive(Debug, Default)]
pub struct SettingsFile {
    /// (flag id, value as the flag would be written), in file order.
    values: Vec<(String, String)>,
    /// The API tokens.
    pub tokens: Vec<TokenConfig>,
}

impl SettingsFile {
    /// Reads `path` and checks every key and value against `serve`, the
    /// serve command; an error says which file, key and value.
    pub fn read(path: &Path, serve: &Command) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("reading config {}: {e}", path.display()))?;
        Self::parse(&text, serve).map_err(|e| format!("config {}: {e}", path.display()))
    }

    /// The settings in `text`, checked against `serve`.
    fn parse(text: &str, serve: &Command) -> Result<Self, String> {
        let table: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        let limit_ids = arg_ids(LimitArgs::augment_args(Command::new(LIMITS_TABLE)));
        let top_ids: Vec<String> = arg_ids(ServeArgs::augment_args(Command::new("serve")))
            .into_iter()
            .filter(|id| !limit_ids.contains(id) && id != CONFIG_KEY)
            .collect();
        let mut file = Self::default();
        for (key, value) in table {
            match (key.as_str(), value) {
                (TOKENS_KEY, tokens) => {
                    file.tokens = tokens
                        .try_into()
                        .map_err(|e| format!("{TOKENS_KEY}: {e}"))?;
                }
                (LIMITS_TABLE, toml::Value::Table(limits)) => {
                    for (key, value) in limits {
                        let id = known(&key, &limit_ids, &format!("[{LIMITS_TABLE}] "))?;
                        file.push(serve, id, &value)?;
                    }
                }
                (LIMITS_TABLE, _) => return Err(format!("{LIMITS_TABLE} must be a table")),
                (key, value) => {
                    let id = known(key, &top_ids, "")?;
                    file.push(serve, id, &value)?;
                }
            }
        }
        Ok(file)
    }

    /// Checks `value` with the parser of flag `id` and keeps it.
    fn push(&mut self, serve: &Command, id: &str, value: &toml::Value) -> Result<(), String> {
        let text = match value {
            toml::Value::String(s) => s.clone(),
            toml::Value::Integer(i) => i.to_string(),
            toml::Value::Float(x) => x.to_string(),
            toml::Value::Boolean(b) => b.to_string(),
            _ => return Err(format!("{id} must be a single value")),
        };
        let arg = serve
            .get_arguments()
            .find(|a| a.get_id() == id)
            .ok_or_else(|| format!("unknown setting {id}"))?;
        // The flag alone in a command of its own, given the value, checks
        // it with the flag's own parser.
        let long = arg.get_long().unwrap_or(id);
        Command::new(serve.get_name().to_string())
            .no_binary_name(true)
            .arg(arg.clone())
            .try_get_matches_from([format!("--{long}={text}")])
            .map_err(|e| {
                let why = std::error::Error::source(&e)
                    .map(|s| format!(": {s}"))
                    .unwrap_or_default();
                format!("{id} = {text:?} is not valid{why}")
            })?;
        self.values.push((id.to_string(), text));
        Ok(())
    }

    /// `serve` with the file's values as the defaults of their flags.
    pub fn apply(&self, serve: Command) -> Command {
        self.values.iter().fold(serve, |serve, (id, text)| {
            serve.mut_arg(id, |arg| arg.default_value(text.clone()))
        })
    }
}

/// `key` if it is one of `ids`, else an error listing them.
fn known<'a>(key: &str, ids: &'a [String], table: &str) -> Result<&'a str, String> {
    ids.iter()
        .find(|id| *id == key)
        .map(String::as_str)
        .ok_or_else(|| format!("unknown setting {table}{key}; known: {}", ids.join(", ")))
}

/// The ids of `command`'s arguments.
fn arg_ids(command: Command) -> Vec<String> {
    command
        .get_arguments()
        .map(|a| a.get_id().to_string())
        .collect()
}
