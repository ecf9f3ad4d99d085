//! `travd eval --evaluation planning`: the service started in-process on
//! a scratch embedded store with the library of `--csv`, the README
//! tour's mission on it (the paper's four sources, the target's samples
//! under 5 degrees), then the planning evaluation on generated maps.

use std::time::{Duration, Instant};

use super::CliError;
use crate::app::{ServeConfig, load_library, start};
use crate::domain::{Batch, MissionDraft, MissionId, MissionSpec, Owner};
use crate::evaluation::planning::{self, PlanningDesign, PlanningReport};
use crate::evaluation::protocol::TargetComparisonDesign;
use crate::samples::{Index, Sample};
use crate::service::{Service, ServiceError};

/// The surface the mission is on.
const TARGET: &str = "rough_sand";
/// Its samples the mission is trained on: those under this pitch.
const GENTLE_DEG: f64 = 5.0;
/// How long the mission's first models may take.
const TRAINING_WAIT: Duration = Duration::from_secs(600);

/// Creates the mission, sends its gentle samples and waits for its slip
/// and power models.
fn trained_mission(service: &Service, samples: &[Sample]) -> Result<MissionId, CliError> {
    let sources = TargetComparisonDesign::paper()
        .sources
        .into_iter()
        .map(str::to_string)
        .collect();
    let spec = MissionSpec::parse(MissionDraft {
        name: "planning evaluation".into(),
        sources: Some(sources),
        indices: None,
        features: None,
        seed: Some(0),
    })
    .map_err(ServiceError::from)?;
    let mission = service.create_mission(spec)?;
    let gentle: Vec<Sample> = samples
        .iter()
        .filter(|s| s.domain == TARGET && !s.anchor && s.pitch_deg < GENTLE_DEG)
        .cloned()
        .collect();
    if gentle.is_empty() {
        return Err(CliError::Usage(format!(
            "the library has no {TARGET} samples under {GENTLE_DEG} degrees for the planning mission"
        )));
    }
    let batch =
        Batch::parse(Owner::Mission(mission.id.as_str()), gentle).map_err(ServiceError::from)?;
    service.ingest_mission_samples(&mission.id, batch)?;
    let began = Instant::now();
    for index in [Index::Slip, Index::Power] {
        loop {
            let model = service.mission_model(&mission.id, index, false)?;
            if model.version >= 1 {
                break;
            }
            if began.elapsed() > TRAINING_WAIT {
                return Err(CliError::Usage(format!(
                    "the mission's {} model was not ready within {} s{}",
                    index.name(),
                    TRAINING_WAIT.as_secs(),
                    model.error.map(|e| format!(": {e}")).unwrap_or_default()
                )));
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }
    Ok(mission.id)
}

/// Runs the planning evaluation on `samples`' library.
pub(super) fn planning(
    samples: &[Sample],
    progress: &dyn Fn(&str),
) -> Result<PlanningReport, CliError> {
    let dir = std::env::temp_dir().join(format!("travd-planning-eval-{}", std::process::id()));
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(crate::app::AppError::from)?;
    let app = runtime.block_on(start(&ServeConfig::for_tests(dir.clone())))?;
    let service = app.service().clone();
    let result = (|| {
        progress("planning: loading the library");
        load_library(&service, samples, "planning evaluation library")?;
        progress("planning: training the mission");
        let mission = trained_mission(&service, samples)?;
        Ok(planning::run(
            &service,
            &mission,
            &PlanningDesign::standard(),
            progress,
        )?)
    })();
    drop(service);
    runtime.block_on(app.stop())?;
    let _ = std::fs::remove_dir_all(&dir);
    result
}
