//! Training one mission model: pure computation over what the store holds,
//! run on a blocking thread by the background trainer.

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::domain::mission::DEFAULT_FEATURES;
use crate::domain::{IndexSettings, Mission, SourceDomain, VersionInfo};
use crate::samples::{Feature, Index, Sample};
use travd_engine::base::data::Dataset;
use travd_engine::base::error::EngineError;
use travd_engine::base::parallel::default_threads;
use travd_engine::export::{ExportLabels, ModelExport};
use travd_engine::gp::exact::GpModel;
use travd_engine::hyper::options::FitOptions;
use travd_engine::hyper::options::SparseOptions;
use travd_engine::learning::reference::ReferenceGpr;
use travd_engine::learning::search::{LearningOptions, SourceModel, WarmStart, learn};

use super::error::ServiceError;
use super::models::{ModelState, ModelStatus};
use super::now_unix;

/// Fits a domain's reference GPR for `index` from its samples and anchors,
/// on pitch alone.
pub fn fit_reference(
    domain: &SourceDomain,
    samples: &[Sample],
    index: Index,
    seed: u64,
    sparse: SparseOptions,
) -> Result<GpModel, ServiceError> {
    fit_reference_on(domain, samples, index, &DEFAULT_FEATURES, seed, sparse)
}

/// [`fit_reference`] with `features` as the inputs. Anchors are of a
/// straight climb on a smooth bed: roll and roughness 0.
pub fn fit_reference_on(
    domain: &SourceDomain,
    samples: &[Sample],
    index: Index,
    features: &[Feature],
    seed: u64,
    sparse: SparseOptions,
) -> Result<GpModel, ServiceError> {
    let rows: Vec<&Sample> = samples
        .iter()
        .filter(|s| s.value(index).is_some())
        .collect();
    if rows.is_empty() {
        return Err(ServiceError::NoSamples {
            domain: domain.name.to_string(),
            index: index.name(),
        });
    }
    let (x, y) = model_rows(&rows, index, domain.name.as_str(), features)?;
    let measured = Dataset::new(&x, &y)?;
    let anchors: Vec<_> = domain
        .anchors
        .iter()
        .filter_map(|a| {
            a.value(index)
                .map(|v| travd_engine::learning::reference::Anchor {
                    x: features
                        .iter()
                        .map(|f| {
                            if *f == Feature::PitchDeg {
                                a.pitch_deg
                            } else {
                                0.0
                            }
                        })
                        .collect(),
                    y: v,
                })
        })
        .collect();
    let fit = FitOptions {
        seed,
        sparse,
        ..FitOptions::default()
    };
    Ok(ReferenceGpr::fit(
        domain.name.as_str(),
        &measured,
        &anchors,
        index.default_kernel(),
        &fit,
    )?
    .model)
}

/// A sparse reference updated with samples appended since it was fitted
/// (method.md §9.4): their summary is added to the old one, the
/// hyperparameters and normalisation stay. Exact repetitions within the
/// new samples are dropped as in a fit.
pub fn update_reference(
    previous: &GpModel,
    appended: &[Sample],
    index: Index,
    owner: &str,
) -> Result<GpModel, ServiceError> {
    let rows: Vec<&Sample> = appended
        .iter()
        .filter(|s| s.value(index).is_some())
        .collect();
    if rows.is_empty() {
        return Ok(previous.clone());
    }
    let (x, y) = model_rows(&rows, index, owner, &DEFAULT_FEATURES)?;
    let x = travd_engine::base::data::points(&x)?;
    Ok(previous.with_appended(x.as_ref(), &y, default_threads())?)
}

/// Inputs and outputs of the `rows` that carry `index`; a sample repeated
/// exactly is two observations (a retried batch is kept out by its
/// idempotency key before it is stored). Every sample must carry every
/// feature: one without is named.
fn model_rows(
    rows: &[&Sample],
    index: Index,
    owner: &str,
    features: &[Feature],
) -> Result<(Vec<Vec<f64>>, Vec<f64>), ServiceError> {
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for s in rows {
        let Some(v) = s.value(index) else { continue };
        let point = features
            .iter()
            .map(|&f| {
                s.feature(f).ok_or_else(|| {
                    ServiceError::Invalid(format!(
                        "a sample of {owner} at pitch {} has no {}, which the model takes",
                        s.pitch_deg,
                        f.name()
                    ))
                })
            })
            .collect::<Result<Vec<f64>, _>>()?;
        x.push(point);
        y.push(v);
    }
    Ok((x, y))
}

/// Most target samples a mission model is conditioned on by default: the
/// most recent ones. Above 64 samples a retrain works over a basis of the
/// target's inputs (method.md §8.3, §8.4), in time and memory linear in
/// the samples; this bounds both (a few seconds and about 250 MB a
/// retrain at the default, docs/benchmarks.md).
pub const MAX_TARGET_SAMPLES: usize = 10_000;

/// What a retrain sees of a mission's samples: only the most recent ones,
/// read without touching the rest, and how many are stored in all.
pub struct TargetSamples {
    /// The most recent samples, in arrival order.
    pub recent: Vec<Sample>,
    /// Samples the mission holds (the model's `trained_on`).
    pub stored: usize,
}

/// Most versions a model's history keeps.
pub const HISTORY_LIMIT: usize = 500;

/// Trains `mission`'s `index` model on `target` with `sources` (of the given
/// data versions), producing the next state after `previous`.
pub fn train(
    mission: &Mission,
    index: Index,
    sources: &[(String, Arc<GpModel>)],
    source_versions: BTreeMap<String, u64>,
    target: &TargetSamples,
    previous: &ModelState,
) -> ModelState {
    let rows: Vec<&Sample> = target
        .recent
        .iter()
        .filter(|s| s.value(index).is_some())
        .collect();
    let keep_previous = |status: ModelStatus, error: String| ModelState {
        status,
        error: Some(error),
        ..previous.clone()
    };
    if rows.len() < 2 {
        return keep_previous(
            ModelStatus::InsufficientData,
            format!(
                "{} target samples with {}; at least 2 are needed",
                rows.len(),
                index.name()
            ),
        );
    }
    let (x, y) = match model_rows(&rows, index, mission.id.as_str(), &mission.features) {
        Ok(rows) => rows,
        Err(e) => return keep_previous(ModelStatus::Failed, e.to_string()),
    };
    if target.stored > target.recent.len() {
        tracing::info!(
            mission = %mission.id,
            index = index.name(),
            stored = target.stored,
            kept = x.len(),
            "conditioning on the most recent target samples"
        );
    }
    let settings = mission.indices.get(&index).copied().unwrap_or_default();
    let warm = warm_start(previous, settings, sources, &mission.features);
    let result = Dataset::new(&x, &y).and_then(|data| {
        learn_model(
            sources,
            &data,
            index,
            settings,
            mission.seed,
            &mission.features,
            warm,
        )
    });
    match result {
        Ok((model, export)) => {
            next_version(previous, model, export, target.stored, source_versions)
        }
        // The mission was deleted: nothing is kept (see `running`).
        Err(EngineError::Cancelled) => previous.clone(),
        Err(EngineError::ZeroVariance { .. }) => keep_previous(
            ModelStatus::InsufficientData,
            "the target samples all have the same value; more varied samples are needed".into(),
        ),
        Err(e) => keep_previous(ModelStatus::Failed, e.to_string()),
    }
}

/// Where a retrain's sigma_T search starts (method.md §8.5): the previous
/// model's, when it was learned the same way from the same sources and
/// features; otherwise nowhere, and the whole grid is searched.
fn warm_start(
    previous: &ModelState,
    settings: IndexSettings,
    sources: &[(String, Arc<GpModel>)],
    features: &[Feature],
) -> Option<WarmStart> {
    let export = previous.export.as_deref()?;
    let same_sources = export.training_data.as_ref().is_some_and(|data| {
        data.sources.len() == sources.len()
            && sources
                .iter()
                .all(|(name, _)| data.sources.contains_key(name))
    });
    let same_features = export.features.len() == features.len()
        && export
            .features
            .iter()
            .zip(features)
            .all(|(a, b)| a == b.name());
    (same_sources
        && same_features
        && export.method == settings.learning.name()
        && export.lambda_threshold == settings.lambda_threshold.get())
    .then_some(WarmStart {
        sigma_t: export.sigma_t,
        full_search_samples: export.search.full_search_samples,
    })
}

/// Learns the transfer model (method.md §3-§5) and its export.
fn learn_model(
    sources: &[(String, Arc<GpModel>)],
    data: &Dataset,
    index: Index,
    settings: IndexSettings,
    seed: u64,
    features: &[Feature],
    warm_start: Option<WarmStart>,
) -> Result<(travd_engine::mixture::mstgpr::MsTgpr, ModelExport), EngineError> {
    let models: Vec<SourceModel> = sources
        .iter()
        .map(|(n, m)| SourceModel {
            name: n.clone(),
            model: m.clone(),
        })
        .collect();
    let options = LearningOptions {
        lambda_threshold: settings.lambda_threshold.get(),
        seed,
        method: settings.learning,
        warm_start,
        ..LearningOptions::default()
    };
    let learned = learn(&models, data, &options)?;
    let labels = ExportLabels {
        index: index.name().into(),
        features: features.iter().map(|f| f.name().to_string()).collect(),
        lambda_threshold: settings.lambda_threshold.get(),
    };
    let export = ModelExport::from_learning(&learned, sources, data, &labels, true)?;
    Ok((learned.model, export))
}

/// The state after `previous` with a newly trained model: the next
/// version, its history entry appended (bounded by [`HISTORY_LIMIT`]).
fn next_version(
    previous: &ModelState,
    model: travd_engine::mixture::mstgpr::MsTgpr,
    export: ModelExport,
    trained_on: usize,
    source_versions: BTreeMap<String, u64>,
) -> ModelState {
    let version = previous.version + 1;
    let trained_at = now_unix();
    let mut history = previous.history.clone();
    history.push(VersionInfo {
        version,
        trained_at,
        trained_on,
        objective: export.objective,
    });
    if history.len() > HISTORY_LIMIT {
        history.drain(..history.len() - HISTORY_LIMIT);
    }
    ModelState {
        version,
        status: ModelStatus::Ready,
        trained_on,
        error: None,
        model: Some(Arc::new(model)),
        export: Some(Arc::new(export)),
        trained_at: Some(trained_at),
        source_versions,
        history,
    }
}
