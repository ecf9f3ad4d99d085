//! A store written by schema v1 (the fixture under tests/fixtures/store-v1,
//! made by this file with TRAVD_WRITE_FIXTURE=1 and kept in the repo) opens,
//! is migrated to the current schema, and serves its library and mission.

use std::path::{Path, PathBuf};

use travd::store::Store;
use travd::store::migrations::current_version;
use travd::store::sled_store::SledStore;

use crate::helpers::{fresh_dir, spawn_app};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/store-v1")
}

/// Writes a v1 store as v1 travd did: four trees, records without the
/// fields later versions added, schema_version 1.
fn write_v1(dir: &Path) {
    let db = sled::open(dir).unwrap();
    let meta = db.open_tree("meta").unwrap();
    meta.insert(b"schema_version", &1u32.to_be_bytes()).unwrap();
    let domains = db.open_tree("domains").unwrap();
    let samples = db.open_tree("domain_samples").unwrap();
    let all = travd::samples::csv::parse_samples(travd::app::DEMO_LIBRARY).unwrap();
    for name in ["gravel", "bedrock"] {
        domains
            .insert(
                name,
                serde_json::to_vec(
                    &serde_json::json!({"name": name, "description": "v1 surface", "anchors": []}),
                )
                .unwrap(),
            )
            .unwrap();
        for (i, s) in all
            .iter()
            .filter(|s| s.domain == name && !s.anchor)
            .enumerate()
        {
            let mut key = name.as_bytes().to_vec();
            key.push(0);
            key.extend_from_slice(&(i as u64).to_be_bytes());
            samples.insert(key, serde_json::to_vec(s).unwrap()).unwrap();
        }
    }
    let missions = db.open_tree("missions").unwrap();
    missions
        .insert(
            "m1",
            serde_json::to_vec(&serde_json::json!({
                "id": "m1", "name": "v1 mission", "sources": ["gravel", "bedrock"],
                "indices": {"slip": {"lambda_threshold": 0.8}}, "features": ["pitch_deg"], "seed": 0
            }))
            .unwrap(),
        )
        .unwrap();
    let target = db.open_tree("mission_samples").unwrap();
    for (i, s) in all
        .iter()
        .filter(|s| s.domain == "rough_sand" && !s.anchor && s.pitch_deg < 5.0)
        .enumerate()
    {
        let mut key = b"m1\0".to_vec();
        key.extend_from_slice(&(i as u64).to_be_bytes());
        target.insert(key, serde_json::to_vec(s).unwrap()).unwrap();
    }
    // Ids to come must not collide with the keys above.
    while db.generate_id().unwrap() < 10_000 {}
    db.flush().unwrap();
}

#[tokio::test]
async fn a_v1_store_opens_upgrades_and_serves() {
    if std::env::var_os("TRAVD_WRITE_FIXTURE").is_some() {
        let _ = std::fs::remove_dir_all(fixture());
        write_v1(&fixture());
    }
    let dir = fresh_dir("migrate");
    std::fs::create_dir_all(&dir).unwrap();
    for entry in walk(&fixture()) {
        let to = dir.join(entry.strip_prefix(fixture()).unwrap());
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(&entry, to).unwrap();
    }
    {
        let store = SledStore::open(&dir).unwrap();
        assert_eq!(store.schema_version().unwrap(), current_version());
        assert_eq!(store.domains().unwrap().len(), 2);
        assert_eq!(store.mission("m1").unwrap().unwrap().sources.len(), 2);
        assert!(store.mission_models().unwrap().is_empty());
    }
    let mut app = spawn_app(dir.clone(), false).await;
    let (_, domains) = app.get("/v1/domains").await;
    assert_eq!(domains.as_array().unwrap().len(), 2, "{domains}");
    let (_, samples) = app.get("/v1/missions/m1/samples").await;
    let n = samples["samples"].as_array().unwrap().len();
    assert!(n > 20);
    // The v1 mission's samples are retrained on at start.
    let model = app.wait_trained_on("m1", "slip", n).await;
    assert_eq!(model["version"], 1);
    app.stop().await;
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).expect("the fixture store exists") {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}
