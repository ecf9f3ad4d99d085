//! Names that are safe store keys and path segments: a source domain's
//! name, a mission id, a mission's human name.

use serde::Serialize;

use super::field::FieldError;

/// Longest name or id.
pub const MAX_NAME_LEN: usize = 64;
/// Longest human mission name.
pub const MAX_TITLE_LEN: usize = 200;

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
    ($(#[$doc:meta])* $name:ident, $what:literal) => {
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
    "domain name"
);
key_type!(
    /// A mission's identifier (`m` and a store-wide sequence number).
    MissionId,
    "mission id"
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
    /// Parses a human name.
    pub fn parse(field: &str, s: &str) -> Result<Self, FieldError> {
        let s = s.trim();
        if s.is_empty() {
            return Err(FieldError::new(field, "is empty"));
        }
        if s.chars().count() > MAX_TITLE_LEN {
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
