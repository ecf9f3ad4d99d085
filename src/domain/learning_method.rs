//! The learning methods as the API document lists them: the engine's
//! `LearningMethod` is not a schema of the API, so its names are mirrored
//! here (a test holds the two together).

use serde::Serialize;

/// Which learning method a mission's index uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = LearningMethod)]
pub enum LearningMethodName {
    /// The paper: random search over lam, grid over sigma_T, softmax weights.
    Paper,
    /// The paper's objective, refined continuously after the random search.
    Refined,
    /// Per-source lam by CV, stacking weights.
    Stacking,
    /// Per-source lam by CV, pseudo-BMA weights.
    PseudoBma,
    /// lam marginalised: each source a mixture over a lam quadrature grid
    /// on [lam_th, 1], weighted by its CV likelihood; sources by pseudo-BMA
    /// on their marginal CV likelihood.
    Marginal,
    /// As `marginal`, with lam over [0, 1]: no source need be similar, and
    /// a source's low-lam components (down to lam = 0, the target data
    /// alone under the source's prior) carry the weight their CV
    /// likelihood gives them; lam_th only splits the weight reported as
    /// similar from the rest.
    MarginalOpen,
}

#[cfg(test)]
mod tests {
    use super::*;
    use travd_engine::learning::calibrated::LearningMethod;

    #[test]
    fn the_schema_lists_every_method_the_engine_knows_by_its_name() {
        let listed = [
            LearningMethodName::Paper,
            LearningMethodName::Refined,
            LearningMethodName::Stacking,
            LearningMethodName::PseudoBma,
            LearningMethodName::Marginal,
            LearningMethodName::MarginalOpen,
        ]
        .map(|m| serde_json::to_value(m).expect("serialises"));
        let known = LearningMethod::ALL.map(|m| serde_json::Value::from(m.name()));
        assert_eq!(listed, known);
        // The engine's own serialisation, which stored records hold, agrees.
        let stored = LearningMethod::ALL.map(|m| serde_json::to_value(m).expect("serialises"));
        assert_eq!(stored, known);
    }
}
