//! Names that are safe store keys and path segments: a source domain's
//! name, a mission id, a mission's human name.

use serde::Serialize;

use super::field::FieldError;

/// Longest name or id.
pub const MAX_NAME_LEN: usize = 64;
/// Longest human mission name.
pub const MAX_TITLE_LEN: usize = 200;

/// [`check_key`]'s rule as a regular expression, for API documents (a test
/// checks the two agree).
pub const KEY_PATTERN: &str = "^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$";

/// [`MissionName`]'s rule as a regular expression: no control character
/// and at least one that is not white space.
pub const TITLE_PATTERN: &str =
    "^[^\\x00-\\x1f\\x7f-\\x9f]*[^\\s\\x00-\\x1f\\x7f-\\x9f][^\\x00-\\x1f\\x7f-\\x9f]*$";

/// A string schema for API documents.
fn string_schema(
    description: &str,
    pattern: &str,
    max_length: usize,
    example: &str,
) -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
    utoipa::openapi::ObjectBuilder::new()
        .schema_type(utoipa::openapi::Type::String)
        .description(Some(description))
        .examples([example])
        .pattern(Some(pattern))
        .min_length(Some(1))
        .max_length(Some(max_length))
        .into()
}

/// 1-64 characters of `[A-Za-z0-9_.-]`, the first a letter or digit (so
/// `.`, `..` and `-x` are refused: they read as paths or flags).
fn check_key(field: &str, what: &str, s: &str) -> Result<(), FieldError> {
    let starts_well = s.chars().next().is_some_and(|c| c.is_ascii_alphanumeric());
    let ok = starts_well
        && s.len() <= MAX_NAME_LEN
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'));
    if ok {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!(
                "{what} {s:?} must be 1-{MAX_NAME_LEN} characters of letters, digits, '_', '-', '.', starting with a letter or digit"
            ),
        ))
    }
}

macro_rules! key_type {
    ($(#[$doc:meta])* $name:ident, $what:literal, $example:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
        #[serde(transparent)]
        pub struct $name(String);

        impl $name {
            /// Parses `s`, naming `field` if it is not a valid key.
            pub fn parse(field: &str, s: &str) -> Result<Self, FieldError> {
                check_key(field, $what, s)?;
                Ok(Self(s.to_string()))
            }

            /// The name as text.
            pub fn as_str(&self) -> &str {
                &self.0
            }
        }

        impl utoipa::PartialSchema for $name {
            fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
                string_schema(
                    concat!(
                        "A ", $what, ": 1-64 letters, digits, '_', '-', '.', ",
                        "starting with a letter or digit."
                    ),
                    KEY_PATTERN,
                    MAX_NAME_LEN,
                    $example,
                )
            }
        }

        impl utoipa::ToSchema for $name {}

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl AsRef<str> for $name {
            fn as_ref(&self) -> &str {
                &self.0
            }
        }

        impl PartialEq<str> for $name {
            fn eq(&self, other: &str) -> bool {
                self.0 == other
            }
        }
    };
}

key_type!(
    /// The name of a source domain of the library.
    DomainName,
    "domain name",
    "gravel"
);
key_type!(
    /// The name of a map of the library.
    MapName,
    "map name",
    "crater_rim"
);
key_type!(
    /// A mission's identifier (`m` and a store-wide sequence number).
    MissionId,
    "mission id",
    "m1"
);

impl MissionId {
    /// The id of the store's `n`-th mission.
    pub fn from_sequence(n: u64) -> Self {
        Self(format!("m{n}"))
    }
}

/// A mission's human name: not blank, at most [`MAX_TITLE_LEN`]
/// characters, no control characters; kept as given but trimmed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct MissionName(String);

impl MissionName {
    /// Parses a human name. Its length is counted as sent, before the
    /// trim, as a schema's `maxLength` counts it.
    pub fn parse(field: &str, s: &str) -> Result<Self, FieldError> {
        let long = s.chars().count() > MAX_TITLE_LEN;
        let s = s.trim();
        if s.is_empty() {
            return Err(FieldError::new(field, "is empty"));
        }
        if long {
            return Err(FieldError::new(
                field,
                format!("is longer than {MAX_TITLE_LEN} characters"),
            ));
        }
        if s.chars().any(char::is_control) {
            return Err(FieldError::new(field, "holds a control character"));
        }
        Ok(Self(s.to_string()))
    }

    /// The name as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl utoipa::PartialSchema for MissionName {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        string_schema(
            "A mission's human name: at most 200 characters, not blank, no control characters; kept trimmed.",
            TITLE_PATTERN,
            MAX_TITLE_LEN,
            "dune climb 1",
        )
    }
}

impl utoipa::ToSchema for MissionName {}

impl std::fmt::Display for MissionName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_refuse_paths_flags_and_odd_characters() {
        assert!(DomainName::parse("name", "loose_sand-2.b").is_ok());
        assert!(MissionId::parse("id", "m12").is_ok());
        for bad in [
            "",
            ".",
            "..",
            "-rf",
            ".hidden",
            "a b",
            "a/b",
            "x\u{0}",
            &"a".repeat(65),
        ] {
            let e = DomainName::parse("name", bad).unwrap_err();
            assert_eq!(e.field, "name", "{bad:?}");
        }
        assert_eq!(MissionId::from_sequence(7).as_str(), "m7");
    }

    #[test]
    fn human_names_are_trimmed_and_bounded() {
        assert_eq!(
            MissionName::parse("name", "  dune 1 ").unwrap().as_str(),
            "dune 1"
        );
        assert!(MissionName::parse("name", "   ").is_err());
        assert!(MissionName::parse("name", "a\nb").is_err());
        assert!(MissionName::parse("name", &"x".repeat(201)).is_err());
    }
}
