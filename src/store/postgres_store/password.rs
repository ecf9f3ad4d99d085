//! Where a store URL without a password finds one, as PostgreSQL's own
//! clients do: the URL's own password, else `PGPASSWORD`, else the line of
//! the password file (`PGPASSFILE`, by default `~/.pgpass`) that matches
//! the host, port, database and user. None of them puts the password on a
//! command line, where `ps` shows it.

use std::path::PathBuf;

use r2d2_postgres::postgres;

/// The variable holding the password itself.
pub const PASSWORD_VARIABLE: &str = "PGPASSWORD";

/// The variable naming the password file.
pub const PASSFILE_VARIABLE: &str = "PGPASSFILE";

/// `config` with its password from the environment when its URL gave none.
pub(super) fn with_environment_password(config: postgres::Config) -> postgres::Config {
    if config.get_password().is_some() {
        return config;
    }
    let variable = std::env::var(PASSWORD_VARIABLE).ok();
    if variable.as_deref().is_some_and(|p| !p.is_empty()) {
        return with_password_from(config, variable);
    }
    let file = std::env::var_os(PASSFILE_VARIABLE)
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|home| PathBuf::from(home).join(".pgpass")));
    let from_file = file
        .and_then(|path| readable_passfile(&path))
        .and_then(|text| {
            let (host, port, database, user) = target(&config);
            password_in(&text, &host, port, &database, &user)
        });
    with_password_from(config, from_file)
}

/// `config` with `password` when its URL gave none; a URL's own password
/// wins, and an empty one is none.
pub(super) fn with_password_from(
    mut config: postgres::Config,
    password: Option<String>,
) -> postgres::Config {
    if config.get_password().is_none()
        && let Some(password) = password.filter(|p| !p.is_empty())
    {
        config.password(password);
    }
    config
}

/// The password file's text, unless others may read it (PostgreSQL's
/// clients ignore such a file too, and say so).
fn readable_passfile(path: &std::path::Path) -> Option<String> {
    use std::os::unix::fs::PermissionsExt;
    let meta = std::fs::metadata(path).ok()?;
    if meta.permissions().mode() & 0o077 != 0 {
        tracing::warn!(
            file = %path.display(),
            "the password file is readable by others: ignored (chmod 600 it)"
        );
        return None;
    }
    std::fs::read_to_string(path).ok()
}

/// Host, port, database and user a configuration connects to, as the
/// password file names them.
fn target(config: &postgres::Config) -> (String, u16, String, String) {
    let host = match config.get_hosts().first() {
        Some(postgres::config::Host::Tcp(name)) => name.clone(),
        Some(postgres::config::Host::Unix(path)) => path.display().to_string(),
        None => "localhost".into(),
    };
    let port = config.get_ports().first().copied().unwrap_or(5432);
    let user = config.get_user().unwrap_or_default().to_string();
    let database = config
        .get_dbname()
        .map_or_else(|| user.clone(), str::to_string);
    (host, port, database, user)
}

/// The password of the first line of a password file that matches:
/// `host:port:database:user:password`, `*` matching anything, `\:` and
/// `\\` standing for `:` and `\`, `#` starting a comment line.
pub(super) fn password_in(
    text: &str,
    host: &str,
    port: u16,
    database: &str,
    user: &str,
) -> Option<String> {
    let port = port.to_string();
    text.lines()
        .filter(|line| !line.trim_start().starts_with('#'))
        .filter_map(fields)
        .find(|f| {
            [host, port.as_str(), database, user]
                .iter()
                .zip(f)
                .all(|(wanted, field)| field == "*" || field == wanted)
        })
        .map(|mut f| f.swap_remove(4))
}

/// The five fields of a line, unescaped; `None` for a line of fewer.
fn fields(line: &str) -> Option<Vec<String>> {
    let mut out = vec![String::new()];
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        match c {
            '\\' => out.last_mut()?.push(chars.next().unwrap_or('\\')),
            ':' if out.len() < 5 => out.push(String::new()),
            c => out.last_mut()?.push(c),
        }
    }
    (out.len() == 5).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_password_comes_from_the_url_or_else_from_the_variable() {
        let parse = |url: &str| -> postgres::Config { url.parse().expect("parses") };
        let given = |config: postgres::Config| config.get_password().map(<[u8]>::to_vec);
        let bare = with_password_from(parse("postgres://travd@db/travd"), Some("s3cret".into()));
        assert_eq!(given(bare), Some(b"s3cret".to_vec()));
        let own = with_password_from(
            parse("postgres://travd:mine@db/travd"),
            Some("s3cret".into()),
        );
        assert_eq!(given(own), Some(b"mine".to_vec()));
        let empty = with_password_from(parse("postgres://travd@db/travd"), Some(String::new()));
        assert_eq!(given(empty), None);
        let unset = with_password_from(parse("postgres://travd@db/travd"), None);
        assert_eq!(given(unset), None);
    }

    #[test]
    fn the_first_matching_line_of_a_password_file_gives_the_password() {
        let file = "# travd's databases\n\
                    db.example:5432:library:rover:first\n\
                    *:5432:library:rover:second\n\
                    db.example:*:*:*:any\\:thing\\\\\n\
                    short:line\n";
        let find = |host, port, db, user| password_in(file, host, port, db, user);
        assert_eq!(
            find("db.example", 5432, "library", "rover").as_deref(),
            Some("first")
        );
        assert_eq!(
            find("other", 5432, "library", "rover").as_deref(),
            Some("second")
        );
        assert_eq!(
            find("db.example", 6543, "travd", "travd").as_deref(),
            Some("any:thing\\"),
            "escapes"
        );
        assert_eq!(find("other", 6543, "library", "rover"), None);
        // The database defaults to the user's name, as in PostgreSQL's clients.
        let config: postgres::Config = "postgres://rover@db.example:5432".parse().unwrap();
        assert_eq!(
            target(&config),
            ("db.example".into(), 5432, "rover".into(), "rover".into())
        );
    }
}
