//! Ordered schema steps, embedded from `migrations/`, applied at open.

use serde::Deserialize;

use super::{StoreError, StoreResult};

/// One step: from `version - 1` to `version`.
#[derive(Debug, Deserialize)]
pub struct Migration {
    /// Version after the step.
    pub version: u32,
    /// What it does.
    pub description: String,
    /// Trees the step creates.
    #[serde(default)]
    pub create_trees: Vec<String>,
    /// Whether the step rewrites one-sample-per-key entries as blocks with
    /// a count per owner (idempotent: only schema-2 entries are rewritten).
    #[serde(default)]
    pub reblock_samples: bool,
}

const STEPS: [&str; 3] = [
    include_str!("../../migrations/0001_create_v1.json"),
    include_str!("../../migrations/0002_models.json"),
    include_str!("../../migrations/0003_sample_blocks.json"),
];

/// Every step, in order; a malformed embedded step is a build-time mistake
/// that the tests catch, reported here as a corrupt record.
pub fn steps() -> StoreResult<Vec<Migration>> {
    let mut out: Vec<Migration> = STEPS
        .iter()
        .map(|s| {
            serde_json::from_str(s).map_err(|e| StoreError::Corrupt {
                tree: "migrations",
                reason: e.to_string(),
            })
        })
        .collect::<StoreResult<_>>()?;
    out.sort_by_key(|m| m.version);
    Ok(out)
}

/// The newest schema this binary knows.
pub fn current_version() -> u32 {
    STEPS.len() as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_are_consecutive_from_one() {
        let steps = steps().unwrap();
        for (i, s) in steps.iter().enumerate() {
            assert_eq!(s.version, i as u32 + 1, "{}", s.description);
        }
        assert_eq!(current_version(), steps.len() as u32);
        assert!(
            steps[0]
                .create_trees
                .contains(&"mission_samples".to_string())
        );
    }
}
