//! Maps and plans on a trained demo mission: a map is stored, listed,
//! replaced and deleted; a tight risk budget takes a pass round a
//! ridge and a loose one goes over it; the plan's joint risk is `route`'s on the legs it
//! returns and not the product of independent legs.

use serde_json::{Value, json};

use crate::helpers::{TestApp, fresh_dir, number as f, spawn_app};

/// 21 rows by 41 columns of 2 m cells, origin (0, 42): flat but for a
/// ridge 4 m high down the middle column (flanks of 10 m at 22 degrees)
/// from row 4 south; rows 0-3 are a flat pass.
fn ridge_map() -> Value {
    let elevation: Vec<Vec<f64>> = (0..21)
        .map(|r| {
            (0..41)
                .map(|c| {
                    let across = (c as f64 - 20.0).abs() / 5.0;
                    if r < 4 {
                        0.0
                    } else {
                        (4.0 * (1.0 - across)).max(0.0)
                    }
                })
                .collect()
        })
        .collect();
    json!({
        "description": "a ridge between start and goal, a pass to the north",
        "origin_x": 0.0, "origin_y": 42.0, "cell_size_m": 2.0,
        "elevation_m": elevation,
    })
}

async fn put(app: &TestApp, path: &str, body: &Value) -> (u16, Value) {
    let r = app
        .client
        .put(format!("{}{path}", app.base))
        .json(body)
        .send()
        .await
        .unwrap();
    (r.status().as_u16(), r.json().await.unwrap_or(Value::Null))
}

/// Where the path crosses the ridge's crest (x = 41): its y.
fn crest_crossing(plan: &Value) -> f64 {
    let at = plan["path"]["coordinates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| f(&p[0]) == 41.0)
        .expect("the path crosses the middle column");
    f(&at[1])
}

#[tokio::test]
async fn a_tight_budget_takes_the_pass_a_loose_one_the_ridge_and_the_risk_is_joint() {
    let dir = fresh_dir("planning");
    let app = spawn_app(dir.clone(), true).await;
    let id = app.tour_mission("planner").await;

    let (status, created) = put(&app, "/v1/maps/hill", &ridge_map()).await;
    assert_eq!(status, 201, "{created}");
    assert_eq!(
        (created["rows"].as_u64(), created["cols"].as_u64()),
        (Some(21), Some(41))
    );
    assert!((f(&created["max_elevation_m"]) - 4.0).abs() < 1e-12);
    let (status, replaced) = put(&app, "/v1/maps/hill", &ridge_map()).await;
    assert_eq!(status, 200, "{replaced}");
    // Beside the demo's crater rim.
    let (_, listed) = app.get("/v1/maps").await;
    let names: Vec<&str> = listed
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|m| m["name"].as_str())
        .collect();
    assert_eq!(names, ["crater_rim", "hill"], "{listed}");

    let plan = |budget: f64| {
        json!({"map": "hill", "start": [1.0, 5.0], "goal": [81.0, 5.0],
               "speed_m_s": 0.05, "y_threshold": 0.3, "max_p_unsafe": budget,
               "samples": 20000, "seed": 3})
    };
    let (status, loose) = app
        .post(&format!("/v1/missions/{id}/plan"), &plan(0.99))
        .await;
    assert_eq!(status, 200, "{loose}");
    let (status, tight) = app
        .post(&format!("/v1/missions/{id}/plan"), &plan(0.01))
        .await;
    assert_eq!(status, 200, "{tight}");
    eprintln!(
        "plans: loose P(unsafe) {} in {} s, tight {} in {} s, {} paths tried",
        loose["evaluation"]["p_risk"],
        loose["evaluation"]["time_s"]["median"],
        tight["evaluation"]["p_risk"],
        tight["evaluation"]["time_s"]["median"],
        tight["front"].as_array().map_or(0, Vec::len)
    );
    assert_eq!(loose["within_budget"], true);
    assert_eq!(tight["within_budget"], true);
    // Rows 4 and south are y <= 33; the pass is y >= 35.
    assert!(
        crest_crossing(&loose) < 34.0,
        "the loose plan goes over: {}",
        loose["path"]
    );
    assert!(
        crest_crossing(&tight) > 34.0,
        "the tight plan takes the pass: {}",
        tight["path"]
    );
    assert!(f(&tight["evaluation"]["p_risk"]) <= 0.01);
    assert!(f(&loose["evaluation"]["p_risk"]) > 0.01);
    let time = |p: &Value| f(&p["evaluation"]["time_s"]["median"]);
    assert!(time(&tight) > time(&loose));
    // The path runs start to goal in cell centres.
    let coordinates = loose["path"]["coordinates"].as_array().unwrap();
    assert_eq!(coordinates[0], json!([1.0, 5.0]));
    assert_eq!(coordinates[coordinates.len() - 1], json!([81.0, 5.0]));

    // Endo et al.'s planner for comparison: one path, by CVaR time with
    // no risk term, judged by the same joint predictive.
    let mut endo = plan(0.01);
    endo["baseline"] = json!("endo2023");
    let (status, endo) = app.post(&format!("/v1/missions/{id}/plan"), &endo).await;
    assert_eq!(status, 200, "{endo}");
    assert_eq!(endo["baseline"], "endo2023");
    assert_eq!(endo["front"].as_array().map(Vec::len), Some(1));
    let endo_p = f(&endo["evaluation"]["p_risk"]);
    assert_eq!(endo["within_budget"], endo_p <= 0.01, "{endo_p}");
    eprintln!(
        "endo2023 at the tight budget: P(unsafe) {endo_p} in {} s, over the ridge: {}",
        endo["evaluation"]["time_s"]["median"],
        crest_crossing(&endo) < 34.0
    );

    // `route` on the returned legs gives the plan's evaluation: the same
    // joint draws for the same seed.
    let (status, route) = app
        .post(
            &format!("/v1/missions/{id}/route"),
            &json!({"segments": loose["segments"], "speed_m_s": 0.05, "y_threshold": 0.3,
                    "samples": 20000, "seed": 3}),
        )
        .await;
    assert_eq!(status, 200, "{route}");
    assert_eq!(route["p_risk"], loose["evaluation"]["p_risk"]);
    // Its climbs fail together: the joint risk is well under what
    // independent legs would give.
    let front = loose["front"].as_array().unwrap();
    let independent = f(&front[0]["independent_p_unsafe"]);
    let joint = f(&loose["evaluation"]["p_risk"]);
    let se = f(&loose["evaluation"]["p_safe"]["standard_error"]);
    assert!(
        joint < independent - 10.0 * se,
        "joint {joint} vs independent {independent}"
    );

    // Off the map, an unknown map, a bad body: refused, naming the field.
    let mut off = plan(0.5);
    off["goal"] = json!([500.0, 5.0]);
    let (status, problem) = app.post(&format!("/v1/missions/{id}/plan"), &off).await;
    assert_eq!(
        (status, problem["field"].as_str()),
        (400, Some("goal")),
        "{problem}"
    );
    let mut unknown = plan(0.5);
    unknown["map"] = json!("nowhere");
    let (status, _) = app.post(&format!("/v1/missions/{id}/plan"), &unknown).await;
    assert_eq!(status, 404);
    let mut ragged = ridge_map();
    ragged["elevation_m"][3] = json!([1.0, 2.0]);
    let (status, problem) = put(&app, "/v1/maps/ragged", &ragged).await;
    assert_eq!(
        (status, problem["field"].as_str()),
        (400, Some("elevation_m[3]")),
        "{problem}"
    );
    let (_, listed) = app.get("/v1/maps").await;
    assert_eq!(
        listed.as_array().unwrap().len(),
        2,
        "nothing stored from a refused map"
    );

    let r = app
        .client
        .delete(format!("{}/v1/maps/hill", app.base))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 204);
    let (status, _) = app.get("/v1/maps/hill").await;
    assert_eq!(status, 404);
}

#[tokio::test]
async fn an_esri_ascii_grid_and_a_geotiff_are_stored_as_their_json_twin() {
    let dir = fresh_dir("esri-map");
    let app = spawn_app(dir.clone(), false).await;
    let grid = "ncols 3\nnrows 2\nxllcorner 10\nyllcorner 20\ncellsize 5\n1 2 3\n4 5 6\n";
    let r = app
        .client
        .put(format!("{}/v1/maps/ascii", app.base))
        .header("content-type", "text/x-ascii-grid")
        .body(grid)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let summary: Value = r.json().await.unwrap();
    let (_, twin) = put(
        &app,
        "/v1/maps/twin",
        &json!({"origin_x": 10.0, "origin_y": 30.0, "cell_size_m": 5.0,
                "elevation_m": [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]}),
    )
    .await;
    // The same heights as a GeoTIFF (f32, exact for these values).
    let tiff = geotiff_of_the_twin();
    let r = app
        .client
        .put(format!("{}/v1/maps/tiff", app.base))
        .header("content-type", "image/tiff")
        .body(tiff)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let from_tiff: Value = r.json().await.unwrap();
    for key in [
        "rows",
        "cols",
        "cell_size_m",
        "origin_x",
        "origin_y",
        "min_elevation_m",
        "max_elevation_m",
    ] {
        assert_eq!(summary[key], twin[key], "{key}");
        assert_eq!(from_tiff[key], twin[key], "{key}");
    }
}

/// The twin's heights as an f32 GeoTIFF: 2 x 3 cells of 5 m, the
/// top-left corner at (10, 30), tied at its corner.
fn geotiff_of_the_twin() -> Vec<u8> {
    use tiff::encoder::{TiffEncoder, colortype};
    use tiff::tags::Tag;
    let mut out = std::io::Cursor::new(Vec::new());
    {
        let mut encoder = TiffEncoder::new(&mut out).unwrap();
        let mut image = encoder.new_image::<colortype::Gray32Float>(3, 2).unwrap();
        image
            .encoder()
            .write_tag(Tag::ModelPixelScaleTag, &[5.0, 5.0, 0.0][..])
            .unwrap();
        image
            .encoder()
            .write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, 10.0, 30.0, 0.0][..])
            .unwrap();
        image
            .write_data(&[1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0])
            .unwrap();
    }
    out.into_inner()
}
