//! Every stored shape of a model record the fixtures hold
//! (tests/fixtures/records) reads as the engine's own reading of it did
//! when the store held engine exports, and a record is written back as
//! those exports were: the disk format is unchanged by the records.

use serde::Serialize;
use serde::de::DeserializeOwned;

use super::*;

const MISSION_MODELS: [(&str, &str); 3] = [
    (
        "mission-model-first.json",
        include_str!("../../tests/fixtures/records/mission-model-first.json"),
    ),
    (
        "mission-model-sparse-source.json",
        include_str!("../../tests/fixtures/records/mission-model-sparse-source.json"),
    ),
    (
        "mission-model-current.json",
        include_str!("../../tests/fixtures/records/mission-model-current.json"),
    ),
];

const REFERENCES: [(&str, &str); 2] = [
    (
        "reference-exact-first.json",
        include_str!("../../tests/fixtures/records/reference-exact-first.json"),
    ),
    (
        "reference-sparse-current.json",
        include_str!("../../tests/fixtures/records/reference-sparse-current.json"),
    ),
];

/// `json` read as record `R` then converted equals the engine type `E`
/// read directly, and writing either gives the same JSON.
fn reads_as_the_engine_read_it<R, E>(name: &str, json: &str)
where
    R: DeserializeOwned + Serialize + for<'a> From<&'a E>,
    E: DeserializeOwned + Serialize + From<R> + PartialEq + std::fmt::Debug,
{
    let record: R = serde_json::from_str(json).unwrap_or_else(|e| panic!("{name}: {e}"));
    let direct: E = serde_json::from_str(json).unwrap_or_else(|e| panic!("{name}: {e}"));
    let written = serde_json::to_value(&record).expect("a record serialises");
    let converted = E::from(record);
    assert_eq!(converted, direct, "{name}");
    assert_eq!(
        written,
        serde_json::to_value(&direct).expect("an export serialises"),
        "{name}"
    );
    assert_eq!(
        serde_json::to_value(R::from(&converted)).expect("a record serialises"),
        written,
        "{name}: record -> export -> record"
    );
}

#[test]
fn every_stored_mission_model_shape_reads_as_it_was_written() {
    for (name, json) in MISSION_MODELS {
        reads_as_the_engine_read_it::<ModelRecord, ModelExport>(name, json);
    }
    // What the older shapes leave out takes its older meaning.
    let first: ModelRecord = serde_json::from_str(MISSION_MODELS[0].1).expect("reads");
    let first = ModelExport::from(first);
    assert_eq!(first.dissimilar_weight, 0.0);
    assert_eq!(first.grown_noise_weight, 0.0);
    // Unknown, so the next retrain searches the whole sigma_T grid.
    assert_eq!(first.search.full_search_samples, 0);
    assert!(first.components.iter().all(|c| c.noise_growth.is_none()));
    let sparse: ModelRecord = serde_json::from_str(MISSION_MODELS[1].1).expect("reads");
    let sparse = ModelExport::from(sparse);
    let sources = &sparse.training_data.expect("has data").sources;
    assert!(matches!(
        sources.get("sand"),
        Some(SourceDataExport::Sparse(SparseExport {
            support: None,
            n: 1200,
            ..
        }))
    ));
}

#[test]
fn every_stored_reference_shape_reads_as_it_was_written() {
    for (name, json) in REFERENCES {
        reads_as_the_engine_read_it::<GpRecord, GpExport>(name, json);
    }
    let first: GpRecord = serde_json::from_str(REFERENCES[0].1).expect("reads");
    assert_eq!(GpExport::from(first).noise_growth, None);
}

#[test]
fn a_kernel_with_another_familys_field_is_refused() {
    // eq. 3's fields with eq. 4's offset: neither family, nor their sum.
    let json = MISSION_MODELS[0].1.replacen(
        r#"{"a1":1.3,"a2":[0.004]}"#,
        r#"{"a1":1.3,"a2":[0.004],"a3":0.1}"#,
        1,
    );
    assert!(serde_json::from_str::<ModelRecord>(&json).is_err());
}
