//! What every evaluation shares: the sample library, the seed, and the
//! reference GPRs, each fitted once per (domain, index) however many
//! evaluations and source sets use it.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError};

use crate::samples::selection::{Selection, domain_data};
use crate::samples::{Feature, Index, Sample};
use travd_engine::hyper::options::FitOptions;
use travd_engine::hyper::options::SparseOptions;
use travd_engine::kernels::kernel::KernelKind;
use travd_engine::learning::calibrated::LearningMethod;
use travd_engine::learning::reference::ReferenceGpr;
use travd_engine::learning::search::SourceModel;

use super::EvaluationError;
use super::protocol::require_domain;

/// Where long evaluations report their steps.
type ProgressHook<'a> = Box<dyn Fn(&str) + Sync + 'a>;

/// The library and the fitted references.
pub struct EvaluationContext<'a> {
    samples: &'a [Sample],
    seed: u64,
    fit: FitOptions,
    references: Mutex<HashMap<(String, Index), Arc<ReferenceGpr>>>,
    progress: Option<ProgressHook<'a>>,
    learning: LearningMethod,
    features: Vec<Feature>,
    power_kernel: KernelKind,
}

impl<'a> EvaluationContext<'a> {
    /// A context over `samples`, every fit and search seeded by `seed`.
    pub fn new(samples: &'a [Sample], seed: u64) -> Self {
        Self {
            samples,
            seed,
            fit: FitOptions {
                seed,
                ..FitOptions::default()
            },
            references: Mutex::new(HashMap::new()),
            progress: None,
            learning: LearningMethod::Paper,
            features: vec![Feature::PitchDeg],
            power_kernel: Index::Power.paper_kernel(),
        }
    }

    /// Fits power's reference GPRs with `kind` instead of the paper's
    /// linear kernel.
    pub fn with_power_kernel(mut self, kind: KernelKind) -> Self {
        self.power_kernel = kind;
        self
    }

    /// The kernel of `index`'s reference GPRs.
    pub fn kernel(&self, index: Index) -> KernelKind {
        match index {
            Index::Power => self.power_kernel,
            Index::Slip => index.paper_kernel(),
        }
    }

    /// Models with `features` as inputs (pitch first) instead of pitch
    /// alone; the references are fitted on them too.
    pub fn with_features(mut self, features: Vec<Feature>) -> Self {
        self.features = features;
        self
    }

    /// The model inputs.
    pub fn features(&self) -> &[Feature] {
        &self.features
    }

    /// Fits reference GPRs sparse as `sparse` says (method.md §9).
    pub fn with_sparse(mut self, sparse: SparseOptions) -> Self {
        self.fit.sparse = sparse;
        self
    }

    /// Learns every MS-TGPR model of the evaluations with `method`.
    pub fn with_learning(mut self, method: LearningMethod) -> Self {
        self.learning = method;
        self
    }

    /// The learning method of the evaluations' MS-TGPR models.
    pub fn learning(&self) -> LearningMethod {
        self.learning
    }

    /// Reports each step of long work to `report` (a progress bar, say).
    pub fn with_progress(mut self, report: impl Fn(&str) + Sync + 'a) -> Self {
        self.progress = Some(Box::new(report));
        self
    }

    /// Announces a step.
    pub fn progress(&self, step: &str) {
        if let Some(report) = &self.progress {
            report(step);
        }
    }

    /// The samples.
    pub fn samples(&self) -> &'a [Sample] {
        self.samples
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Fit settings of every GPR.
    pub fn fit_options(&self) -> &FitOptions {
        &self.fit
    }

    /// The reference GPR of `domain` on all its data with its anchors.
    pub fn reference(
        &self,
        domain: &str,
        index: Index,
    ) -> Result<Arc<ReferenceGpr>, EvaluationError> {
        let key = (domain.to_string(), index);
        if let Some(r) = self
            .references
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get(&key)
        {
            return Ok(r.clone());
        }
        require_domain(self.samples, domain)?;
        let data = domain_data(
            self.samples,
            domain,
            index,
            &self.features,
            Selection::all(),
        )?;
        let fitted = Arc::new(ReferenceGpr::fit(
            domain,
            &data.measured,
            &data.anchors,
            self.kernel(index),
            &self.fit,
        )?);
        self.references
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .insert(key, fitted.clone());
        Ok(fitted)
    }

    /// The reference GPRs of `names` as learning sources.
    pub fn sources<S: AsRef<str>>(
        &self,
        names: &[S],
        index: Index,
    ) -> Result<Vec<SourceModel>, EvaluationError> {
        names
            .iter()
            .map(|name| {
                let reference = self.reference(name.as_ref(), index)?;
                Ok(SourceModel {
                    name: name.as_ref().to_string(),
                    model: Arc::new(reference.model.clone()),
                })
            })
            .collect()
    }
}
