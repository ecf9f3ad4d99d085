//! The engine's answers as the API shows them: predictive summaries,
//! support, risk labels and fitted hyperparameters. Each mirrors an engine
//! type field for field and is made from it by `From`, so the engine can
//! rename or regroup its own fields without changing the API; the OpenAPI
//! schemas are derived here, never on the engine's types.

use std::sync::Arc;

use serde::Serialize;

use crate::domain::query::PointDetail;
use travd_engine::base::data as engine_data;
use travd_engine::base::support as engine_support;
use travd_engine::kernels::kernel as engine_kernel;
use travd_engine::mixture::risk as engine_risk;
use travd_engine::mixture::summary as engine_summary;

/// One component's part in a point's prediction.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct ComponentSummary {
    /// Source domain.
    #[schema(value_type = String)]
    pub source: Arc<str>,
    /// The component's similarity lambda (a method may give a source
    /// several, each with its own weight).
    pub lambda: f64,
    /// Mixture weight.
    pub weight: f64,
    /// Component mean.
    pub mean: f64,
    /// Component observation variance.
    pub variance: f64,
    /// Whether this is the component under the hypothesis that the target
    /// noise grows beyond the target's samples (method.md §10.2); such a
    /// method lists each component twice, with the noise at its fitted
    /// level and grown, splitting its weight.
    pub grown_noise: bool,
}

/// The predictive distribution at one point.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct PointSummary {
    /// Features of the point.
    pub x: Vec<f64>,
    /// Mixture mean.
    pub mean: f64,
    /// Variance of an observation.
    pub variance: f64,
    /// Variance of the latent function.
    pub latent_variance: f64,
    /// Central 95% interval of an observation, from the mixture quantiles.
    pub interval95: [f64; 2],
    /// P(y >= y_threshold) for an observation (eq. 17), when there is a
    /// threshold.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub p_risk: Option<f64>,
    /// Where the point stands on the model's data (method.md §12).
    pub support: PointSupport,
    /// The mixture's components at the point, when the query asks for
    /// them (`components: true`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub components: Option<Vec<ComponentSummary>>,
}

/// One source's part in a mixture, over its components.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SourceSummary {
    /// Source domain.
    pub source: String,
    /// Total weight of its components.
    pub weight: f64,
    /// Weight-averaged lambda of its components (the posterior mean of
    /// lambda for a method that spreads a source over several); the plain
    /// mean when all its weights are 0.
    pub lambda: f64,
    /// How many components it has.
    pub components: usize,
}

/// How far one predicted point stands from the model's data (§12).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct PointSupport {
    /// Whether the point lies inside the box of the target's own samples.
    pub in_target_box: bool,
    /// The mixture weight on components that transfer (lambda > 0) from a
    /// source whose measured inputs' box holds the point, in [0, 1].
    pub supported_weight: f64,
    /// Whether neither the target's samples nor any component's source
    /// data surround the point: its answer is the models' extrapolation.
    pub extrapolated: bool,
}

/// eq. 16's label.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RiskLabel {
    /// `p_risk >= p_threshold`.
    High,
    /// Otherwise.
    Low,
}

/// eq. 3: `k(x,x') = a1 exp(-(x-x')^T diag(a2) (x-x'))`.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
// Each family's schema refuses the others' fields, so the `oneOf` of
// [`Kernel`] holds: the sum's fields would satisfy the parts' otherwise.
#[serde(deny_unknown_fields)]
pub struct SquaredExponential {
    /// Signal variance a1.
    pub a1: f64,
    /// Inverse squared length scales a2, one per feature.
    pub a2: Vec<f64>,
}

/// eq. 4: `k(x,x') = a3 + a4 x^T x'`.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
// Each family's schema refuses the others' fields, so the `oneOf` of
// [`Kernel`] holds: the sum's fields would satisfy the parts' otherwise.
#[serde(deny_unknown_fields)]
pub struct Linear {
    /// Offset variance a3.
    pub a3: f64,
    /// Slope variance a4.
    pub a4: f64,
}

/// `k(x,x') = a3 + a4 x^T x' + a1 exp(-(x-x')^T diag(a2) (x-x'))`.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
// Each family's schema refuses the others' fields, so the `oneOf` of
// [`Kernel`] holds: the sum's fields would satisfy the parts' otherwise.
#[serde(deny_unknown_fields)]
pub struct LinearSe {
    /// Offset variance a3 (the linear part).
    pub a3: f64,
    /// Slope variance a4 (the linear part).
    pub a4: f64,
    /// Signal variance a1 of the departure (the SE part).
    pub a1: f64,
    /// Inverse squared length scales a2 of the departure, one per feature.
    pub a2: Vec<f64>,
}

/// A kernel's hyperparameters: the bare fields of its family (`{a1, a2}`,
/// `{a3, a4}` or `{a3, a4, a1, a2}`).
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
#[serde(untagged)]
pub enum Kernel {
    /// eq. 4 + eq. 3.
    LinearSe(LinearSe),
    /// eq. 3.
    SquaredExponential(SquaredExponential),
    /// eq. 4.
    Linear(Linear),
}

/// Output normalisation `y~ = (y - mean) / std` (method.md §2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Normalization {
    /// Mean of the training outputs.
    pub mean: f64,
    /// Population standard deviation of the training outputs.
    pub std: f64,
}

impl From<engine_summary::ComponentSummary> for ComponentSummary {
    fn from(c: engine_summary::ComponentSummary) -> Self {
        Self {
            source: c.source,
            lambda: c.lambda,
            weight: c.weight,
            mean: c.mean,
            variance: c.variance,
            grown_noise: c.grown_noise,
        }
    }
}

impl PointSummary {
    /// The view of the engine's summary `p`, with its components when
    /// `detail` asks for them.
    pub fn of(p: engine_summary::PointSummary, detail: PointDetail) -> Self {
        let components = match detail {
            PointDetail::Components => Some(p.components.into_iter().map(Into::into).collect()),
            PointDetail::Summary => None,
        };
        Self {
            x: p.x,
            mean: p.mean,
            variance: p.variance,
            latent_variance: p.latent_variance,
            interval95: p.interval95,
            p_risk: p.p_risk,
            support: p.support.into(),
            components,
        }
    }
}

impl From<engine_summary::SourceSummary> for SourceSummary {
    fn from(s: engine_summary::SourceSummary) -> Self {
        Self {
            source: s.source,
            weight: s.weight,
            lambda: s.lambda,
            components: s.components,
        }
    }
}

impl From<engine_support::PointSupport> for PointSupport {
    fn from(s: engine_support::PointSupport) -> Self {
        Self {
            in_target_box: s.in_target_box,
            supported_weight: s.supported_weight,
            extrapolated: s.extrapolated,
        }
    }
}

impl From<engine_risk::RiskLabel> for RiskLabel {
    fn from(l: engine_risk::RiskLabel) -> Self {
        match l {
            engine_risk::RiskLabel::High => Self::High,
            engine_risk::RiskLabel::Low => Self::Low,
        }
    }
}

impl From<&engine_kernel::Kernel> for Kernel {
    fn from(k: &engine_kernel::Kernel) -> Self {
        match k {
            engine_kernel::Kernel::LinearSe(k) => Self::LinearSe(LinearSe {
                a3: k.a3,
                a4: k.a4,
                a1: k.a1,
                a2: k.a2.clone(),
            }),
            engine_kernel::Kernel::SquaredExponential(k) => {
                Self::SquaredExponential(SquaredExponential {
                    a1: k.a1,
                    a2: k.a2.clone(),
                })
            }
            engine_kernel::Kernel::Linear(k) => Self::Linear(Linear { a3: k.a3, a4: k.a4 }),
        }
    }
}

impl From<engine_data::Normalization> for Normalization {
    fn from(n: engine_data::Normalization) -> Self {
        Self {
            mean: n.mean,
            std: n.std,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use travd_engine::KernelKind;

    /// A view serialises as the engine's type did: the API's JSON is the
    /// same whichever of the two is written.
    fn same_json<E: Serialize, V: Serialize>(engine: &E, view: &V) {
        assert_eq!(
            serde_json::to_value(engine).expect("engine type serialises"),
            serde_json::to_value(view).expect("view serialises")
        );
    }

    #[test]
    fn kernels_and_normalisations_show_as_the_engine_writes_them() {
        for (kind, d) in [
            (KernelKind::SquaredExponential, 2),
            (KernelKind::Linear, 1),
            (KernelKind::LinearSe, 3),
        ] {
            let params: Vec<f64> = (0..kind.n_params(d)).map(|i| 0.1 * i as f64).collect();
            let k = engine_kernel::Kernel::from_log_params(kind, d, &params);
            same_json(&k, &Kernel::from(&k));
        }
        let n = engine_data::Normalization {
            mean: 0.25,
            std: 1.5,
        };
        same_json(&n, &Normalization::from(n));
    }

    #[test]
    fn summaries_support_and_labels_show_as_the_engine_writes_them() {
        let support = engine_support::PointSupport {
            in_target_box: false,
            supported_weight: 0.75,
            extrapolated: true,
        };
        let component = engine_summary::ComponentSummary {
            source: Arc::from("sand"),
            lambda: 0.9,
            weight: 0.6,
            mean: 0.2,
            variance: 0.01,
            grown_noise: true,
        };
        for p_risk in [None, Some(0.3)] {
            let point = engine_summary::PointSummary {
                x: vec![12.0],
                mean: 0.2,
                variance: 0.02,
                latent_variance: 0.015,
                interval95: [0.1, 0.3],
                p_risk,
                support,
                components: vec![component.clone()],
            };
            let with = PointSummary::of(point.clone(), PointDetail::Components);
            same_json(&point, &with);
            let without =
                serde_json::to_value(PointSummary::of(point.clone(), PointDetail::Summary))
                    .expect("serialises");
            let mut expected = serde_json::to_value(&point).expect("serialises");
            expected
                .as_object_mut()
                .expect("an object")
                .remove("components");
            assert_eq!(without, expected, "the summary drops only the components");
        }
        let source = engine_summary::SourceSummary {
            source: "sand".into(),
            weight: 0.6,
            lambda: 0.9,
            components: 2,
        };
        same_json(&source, &SourceSummary::from(source.clone()));
        for label in [engine_risk::RiskLabel::High, engine_risk::RiskLabel::Low] {
            same_json(&label, &RiskLabel::from(label));
        }
    }
}
