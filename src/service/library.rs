//! The source library: domains, their samples and their reference GPRs,
//! refitted in the background whenever a domain's data changes.

use std::sync::PoisonError;

use crate::domain::mission::DEFAULT_FEATURES;
use crate::domain::{Batch, DomainName, MissionId, ReferenceFit, SourceDomain, parse_anchors};
use crate::samples::{Feature, Index, Sample};
use crate::store::StoreError;
use travd_engine::export::{DataExport, GpDataExport, GpExport};

use super::Ingested;
use super::error::ServiceError;
use super::model_views::DataView;
use super::models::ModelStatus;
use super::references::{Reference, ReferenceState};
use super::trainer::Job;
use super::training::{fit_reference, fit_reference_on, update_reference};
use super::views::{DomainSummary, Promotion, ReferenceModelView, ReferenceView};
use super::{Service, now_unix};

/// A sparse reference is updated in place until its domain holds this many
/// times the samples its hyperparameters were fitted on; then it is refitted.
pub const REFIT_GROWTH: f64 = 2.0;

/// A fit just computed, on its way to the store.
struct Fit {
    model: travd_engine::gp::exact::GpModel,
    samples_seen: usize,
    fitted_on: usize,
    started: std::time::Instant,
}

impl Service {
    /// Every domain.
    pub fn domains(&self) -> Result<Vec<DomainSummary>, ServiceError> {
        self.store
            .domains()?
            .into_iter()
            .map(|d| {
                Ok(DomainSummary {
                    n_samples: self.store.domain_sample_count(d.name.as_str())?,
                    n_anchors: d.anchors.len(),
                    name: d.name,
                    description: d.description,
                    provenance: d.provenance,
                    data_version: d.data_version,
                })
            })
            .collect()
    }

    /// Creates or updates a domain's description and anchors.
    #[tracing::instrument(skip_all, fields(domain = name.as_str()))]
    pub fn put_domain(
        &self,
        name: &DomainName,
        description: String,
        anchors: Vec<Sample>,
    ) -> Result<SourceDomain, ServiceError> {
        let anchors = parse_anchors(name.as_str(), anchors)?;
        let _change = self.library_change();
        let provenance = self.store.domain(name.as_str())?.and_then(|d| d.provenance);
        let record = SourceDomain {
            name: name.clone(),
            description,
            anchors,
            provenance,
            data_version: self.store.next_id()?,
        };
        self.store.put_domain(&record)?;
        self.store.flush()?;
        self.domain_changed(name);
        Ok(record)
    }

    /// A domain, or not found.
    pub fn domain_record(&self, name: &str) -> Result<SourceDomain, ServiceError> {
        self.store
            .domain(name)?
            .ok_or_else(|| ServiceError::NotFound(format!("domain {name:?}")))
    }

    /// Appends measured samples to an existing domain (a misspelt name
    /// is not found, never a new domain: `put_domain` creates one), all or
    /// nothing, durable before it returns. Returns the domain's total.
    #[tracing::instrument(skip_all, fields(domain = name.as_str(), samples = batch.samples().len()))]
    pub fn ingest_domain_samples(
        &self,
        name: &DomainName,
        batch: Batch,
    ) -> Result<Ingested, ServiceError> {
        let _change = self.library_change();
        self.domain_record(name.as_str())?;
        let version = self.store.next_id()?;
        let appended = self.store.append_domain_samples(
            name.as_str(),
            batch.samples(),
            version,
            batch.receipt().as_ref(),
        )?;
        if appended.replayed {
            return Ok(Ingested::of(&batch, appended));
        }
        self.store.flush()?;
        metrics::counter!("travd_ingested_samples_total", "owner" => "domain")
            .increment(batch.len() as u64);
        self.domain_changed(name);
        Ok(Ingested::of(&batch, appended))
    }

    /// A domain's measured samples.
    pub fn domain_samples(&self, name: &DomainName) -> Result<Vec<Sample>, ServiceError> {
        self.domain_record(name.as_str())?;
        Ok(self.store.domain_samples(name.as_str())?)
    }

    /// Deletes a domain no mission uses.
    #[tracing::instrument(skip_all, fields(domain = name.as_str()))]
    pub fn delete_domain(&self, name: &DomainName) -> Result<(), ServiceError> {
        let _change = self.library_change();
        let users: Vec<String> = self
            .store
            .missions()?
            .into_iter()
            .filter(|m| m.uses(name.as_str()))
            .map(|m| m.id.to_string())
            .collect();
        if !users.is_empty() {
            return Err(ServiceError::Conflict(format!(
                "domain {name:?} is a source of missions {}; it cannot be deleted while they use it",
                users.join(", ")
            )));
        }
        if !self.store.delete_domain(name.as_str())? {
            return Err(ServiceError::NotFound(format!(
                "domain {:?}",
                name.as_str()
            )));
        }
        self.store.flush()?;
        self.references.forget(name.as_str());
        Ok(())
    }

    /// Adds a mission's samples to the library as a new source domain:
    /// today's target is tomorrow's source (the paper's lifelong learning).
    #[tracing::instrument(skip_all, fields(mission = id.as_str(), domain = %request.domain))]
    pub fn promote(
        &self,
        id: &MissionId,
        request: Promotion,
    ) -> Result<SourceDomain, ServiceError> {
        let mission = self.mission(id)?;
        let name = DomainName::parse("domain", &request.domain)?;
        let _change = self.library_change();
        if self.store.domain(name.as_str())?.is_some() {
            return Err(ServiceError::Exists(format!("domain {:?}", name.as_str())));
        }
        let samples: Vec<Sample> = self
            .store
            .mission_samples(id.as_str())?
            .into_iter()
            .map(|mut s| {
                s.domain = name.to_string();
                s
            })
            .collect();
        if samples.is_empty() {
            return Err(ServiceError::Conflict(format!(
                "mission {id} has no samples to promote"
            )));
        }
        let provenance = format!(
            "promoted from mission {} ({:?}) with {} samples at {}",
            mission.id,
            mission.name.as_str(),
            samples.len(),
            crate::domain::SampleTime::from_unix(now_unix()).as_str()
        );
        let record = SourceDomain {
            name: name.clone(),
            description: request.description.unwrap_or_else(|| {
                format!("in-situ samples of mission {:?}", mission.name.as_str())
            }),
            anchors: vec![],
            provenance: Some(provenance),
            data_version: self.store.next_id()?,
        };
        self.store.put_domain(&record)?;
        let version = self.store.next_id()?;
        self.store
            .append_domain_samples(name.as_str(), &samples, version, None)?;
        self.store.flush()?;
        self.domain_changed(&name);
        tracing::info!(mission = %id, domain = %name, samples = samples.len(), "mission promoted to a source domain");
        Ok(SourceDomain {
            data_version: version,
            ..record
        })
    }

    /// The persisted fit of a domain's index, if one decodes: a quarantined
    /// one is refitted, and the new fit replaces (and releases) it.
    pub(super) fn stored_reference(
        &self,
        name: &str,
        index: Index,
    ) -> Result<Option<ReferenceFit>, ServiceError> {
        match self.store.reference(name, index) {
            Ok(r) => Ok(r),
            Err(StoreError::Corrupt { .. }) => Ok(None),
            Err(e) => Err(e.into()),
        }
    }

    /// The reference GPR of a domain for its current data: from memory, else
    /// from the store, else fitted now (and persisted).
    pub fn reference(&self, name: &str, index: Index) -> Result<Reference, ServiceError> {
        let domain = self.domain_record(name)?;
        let version = domain.data_version;
        if let Some(r) = self.references.current(name, index, version) {
            return Ok(r);
        }
        let lock = self.references.fit_lock(name, index);
        let _fitting = lock.lock().unwrap_or_else(PoisonError::into_inner);
        // Whoever held the lock may have fitted it meanwhile.
        if let Some(r) = self.references.current(name, index, version) {
            return Ok(r);
        }
        // A reference fitted under another kernel (an older default) is
        // fitted again rather than served.
        if let Some(stored) = self.stored_reference(name, index)?
            && stored.data_version == version
            && stored.model.hyperparameters.kind() == index.default_kernel()
            && stored.model.noise_growth.is_some()
        {
            let reference = Reference {
                model: std::sync::Arc::new(stored.model.to_model()?),
                data_version: version,
                fitted_at: stored.fitted_at,
            };
            self.references.set_ready(name, index, reference.clone());
            return Ok(reference);
        }
        self.references
            .set_status(name, index, ModelStatus::Training, None);
        let started = std::time::Instant::now();
        match self.fit_or_update(&domain, index) {
            Ok((model, samples_seen, fitted_on)) => {
                let fit = Fit {
                    model,
                    samples_seen,
                    fitted_on,
                    started,
                };
                self.keep_fit(&domain, index, fit)
            }
            Err(e) => {
                let status = match e {
                    ServiceError::NotReady(_) | ServiceError::NoSamples { .. } => {
                        ModelStatus::InsufficientData
                    }
                    _ => ModelStatus::Failed,
                };
                self.references
                    .set_status(name, index, status, Some(e.to_string()));
                Err(e)
            }
        }
    }

    /// The reference GPR of a domain on `features`: pitch alone is the
    /// shared, persisted [`Self::reference`]; other inputs (a mission that
    /// models roll or roughness) are fitted on first use and kept in memory
    /// for the domain's data version.
    pub fn reference_on(
        &self,
        name: &str,
        index: Index,
        features: &[Feature],
    ) -> Result<Reference, ServiceError> {
        if features == DEFAULT_FEATURES {
            return self.reference(name, index);
        }
        let domain = self.domain_record(name)?;
        let version = domain.data_version;
        if let Some(r) = self.references.current_on(name, index, features, version) {
            return Ok(r);
        }
        let lock = self.references.fit_lock(name, index);
        let _fitting = lock.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(r) = self.references.current_on(name, index, features, version) {
            return Ok(r);
        }
        let samples = self.store.domain_samples(name)?;
        let model = fit_reference_on(&domain, &samples, index, features, 0, self.settings.sparse)?;
        let reference = Reference {
            model: std::sync::Arc::new(model),
            data_version: version,
            fitted_at: now_unix(),
        };
        self.references
            .set_on(name, index, features, reference.clone());
        Ok(reference)
    }

    /// Writes a finished fit back and makes it current, if the domain still
    /// holds the data it was fitted on.
    fn keep_fit(
        &self,
        domain: &SourceDomain,
        index: Index,
        fit: Fit,
    ) -> Result<Reference, ServiceError> {
        let Fit {
            model,
            samples_seen,
            fitted_on,
            started,
        } = fit;
        let name = domain.name.as_str();
        let version = domain.data_version;
        let fitted_at = now_unix();
        // Written back only for the data it was fitted on: a domain
        // deleted or changed meanwhile gets nothing.
        let _still = self.library_still();
        match self.store.domain(name)?.map(|d| d.data_version) {
            None => {
                self.references.forget(name);
                return Err(ServiceError::NotFound(format!(
                    "domain {name:?} (deleted while it was fitted)"
                )));
            }
            // Changed: this fit answers the caller, the fit of the
            // new data (already queued) is what gets kept.
            Some(current) if current != version => {
                return Ok(Reference {
                    model: std::sync::Arc::new(model),
                    data_version: version,
                    fitted_at,
                });
            }
            Some(_) => {}
        }
        self.store.put_reference(&ReferenceFit {
            domain: domain.name.clone(),
            index,
            data_version: version,
            fitted_at,
            model: GpExport::of(&model),
            samples_seen,
            fitted_on,
            anchors: domain.anchors.clone(),
        })?;
        self.store.flush()?;
        metrics::histogram!("travd_reference_fit_seconds").record(started.elapsed().as_secs_f64());
        let reference = Reference {
            model: std::sync::Arc::new(model),
            data_version: version,
            fitted_at,
        };
        self.references.set_ready(name, index, reference.clone());
        tracing::info!(
            domain = name,
            index = index.name(),
            data_version = version,
            samples = samples_seen,
            updated = fitted_on < samples_seen,
            "reference GPR fitted"
        );
        Ok(reference)
    }

    /// The reference for a domain's current data: a sparse one updated with
    /// the samples appended since (no refit) while the data has grown by
    /// less than [`REFIT_GROWTH`] since its hyperparameters were fitted and
    /// its anchors are unchanged; otherwise a fit on every sample. Returns
    /// the model, the samples it covers and the samples its
    /// hyperparameters were fitted on.
    fn fit_or_update(
        &self,
        domain: &SourceDomain,
        index: Index,
    ) -> Result<(travd_engine::gp::exact::GpModel, usize, usize), ServiceError> {
        let name = domain.name.as_str();
        let total = self.store.domain_sample_count(name)?;
        if let Some(stored) = self.stored_reference(name, index)?
            && matches!(stored.model.data, GpDataExport::Sparse(_))
            && stored.model.hyperparameters.kind() == index.default_kernel()
            && stored.model.noise_growth.is_some()
            && stored.anchors == domain.anchors
            && stored.samples_seen <= total
            && (total as f64) <= REFIT_GROWTH * stored.fitted_on as f64
        {
            let appended = self.store.domain_samples_from(name, stored.samples_seen)?;
            let previous = match self.references.state(name, index).and_then(|s| s.ready) {
                Some(r) if r.data_version == stored.data_version => r.model,
                _ => std::sync::Arc::new(stored.model.to_model()?),
            };
            let model = update_reference(&previous, &appended, index, name)?;
            return Ok((
                model,
                stored.samples_seen + appended.len(),
                stored.fitted_on,
            ));
        }
        let samples = self.store.domain_samples(name)?;
        let model = fit_reference(domain, &samples, index, 0, self.settings.sparse)?;
        Ok((model, samples.len(), samples.len()))
    }

    /// Fits (or loads) every reference GPR of a domain: the background job
    /// after a change. An index without data is not an error.
    #[tracing::instrument(skip_all, fields(domain = name.as_str()))]
    pub fn refit_domain(&self, name: &DomainName) -> Result<(), ServiceError> {
        for index in Index::ALL {
            match self.reference(name.as_str(), index) {
                Ok(_) | Err(ServiceError::NotReady(_) | ServiceError::NoSamples { .. }) => {}
                // Deleted meanwhile: nothing to fit.
                Err(ServiceError::NotFound(_)) => return Ok(()),
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// A domain's reference GPR as the API shows it; never fits.
    pub fn reference_view(
        &self,
        name: &DomainName,
        index: Index,
        with_data: bool,
    ) -> Result<ReferenceView, ServiceError> {
        let domain = self.domain_record(name.as_str())?;
        let state = self.reference_state(name.as_str(), index, domain.data_version)?;
        let (mut status, mut error, ready) = match state {
            Some(s) => (s.status, s.error, s.ready),
            // Nothing fitted and no fit asked for: one is queued at start for
            // every domain, so this is a fit on its way.
            None => (ModelStatus::Training, None, None),
        };
        // A mission may have fitted the current version on its own.
        if ready
            .as_ref()
            .is_some_and(|r| r.data_version == domain.data_version)
        {
            (status, error) = (ModelStatus::Ready, None);
        }
        Ok(ReferenceView {
            domain: name.clone(),
            index,
            status,
            data_version: domain.data_version,
            version: ready.as_ref().map(|r| r.data_version),
            error,
            model: ready.map(|r| ReferenceModelView {
                fitted_at: r.fitted_at,
                hyperparameters: r.model.kernel().into(),
                normalization: r.model.normalization().into(),
                noise_variance: r.model.noise_variance(),
                log_marginal_likelihood: r.model.log_marginal_likelihood(),
                n_training: r.model.n_training(),
                sparse_basis: r.model.sparse_posterior().map(|p| p.weights().len()),
                data: with_data
                    .then(|| r.model.data().map(|d| DataView::from(DataExport::of(d))))
                    .flatten(),
            }),
        })
    }

    /// What is known of a domain's reference, the last fit loaded from the
    /// store after a restart; never fits.
    pub(super) fn reference_state(
        &self,
        name: &str,
        index: Index,
        data_version: u64,
    ) -> Result<Option<ReferenceState>, ServiceError> {
        let state = self.references.state(name, index);
        if state.as_ref().is_some_and(|s| s.ready.is_some()) {
            return Ok(state);
        }
        let Some(stored) = self.stored_reference(name, index)? else {
            return Ok(state);
        };
        // After a restart the last fit is on disk only.
        let reference = Reference {
            model: std::sync::Arc::new(stored.model.to_model()?),
            data_version: stored.data_version,
            fitted_at: stored.fitted_at,
        };
        self.references.set_ready(name, index, reference);
        if stored.data_version != data_version {
            self.references
                .set_status(name, index, ModelStatus::Training, None);
        }
        Ok(self.references.state(name, index))
    }

    /// A domain's data changed: refit its references, then the missions
    /// that use it.
    fn domain_changed(&self, name: &DomainName) {
        for index in Index::ALL {
            self.references
                .set_status(name.as_str(), index, ModelStatus::Training, None);
        }
        self.submit(Job::Reference(name.clone()));
        match self.store.missions() {
            Ok(missions) => {
                for m in missions.iter().filter(|m| m.uses(name.as_str())) {
                    self.schedule_mission(m);
                }
            }
            // The data is stored; only the retrain of its users is missed
            // until their next sample or a restart.
            Err(e) => {
                tracing::error!(domain = %name, error = %e, "could not list the missions to retrain after a domain changed")
            }
        }
    }
}
