//! Validated names: what the transport hands the core is already safe to
//! use as a store key.

use super::error::ServiceError;

/// Checks a domain or mission name: 1-64 characters of `[A-Za-z0-9_.-]`.
pub fn check_name(what: &str, name: &str) -> Result<(), ServiceError> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'));
    if ok {
        Ok(())
    } else {
        Err(ServiceError::Invalid(format!(
            "{what} name {name:?} must be 1-64 characters of letters, digits, '_', '-', '.'"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        assert!(check_name("domain", "loose_sand-2.b").is_ok());
        for bad in ["", "a b", "a/b", "x\u{0}", &"a".repeat(65)] {
            assert!(check_name("domain", bad).is_err(), "{bad:?}");
        }
    }
}
