//! A map's layers under a trained demo mission, on a plane tilted east:
//! the pitch and roll are the plane's own; P(unsafe) is what `risk`
//! answers at that pitch, before and after a new model version; time and
//! energy follow from slip and power; PNG and GeoTIFF carry the same grid.

use serde_json::{Value, json};

use crate::helpers::{TestApp, demo_rows, fresh_dir, number as f, spawn_app};

const ROWS: usize = 6;
const COLS: usize = 8;

/// 6 x 8 cells of 2 m rising 0.2 m per cell eastwards: 5.71 degrees up
/// towards the east, level north-south.
fn plane() -> Value {
    let elevation: Vec<Vec<f64>> = (0..ROWS)
        .map(|_| (0..COLS).map(|c| 0.2 * c as f64).collect())
        .collect();
    json!({"origin_x": 100.0, "origin_y": 200.0, "cell_size_m": 2.0, "elevation_m": elevation})
}

fn values(layer: &Value) -> Vec<Vec<Option<f64>>> {
    layer["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|row| row.as_array().unwrap().iter().map(Value::as_f64).collect())
        .collect()
}

async fn layer(app: &TestApp, id: &str, query: &str) -> Value {
    let (status, v) = app
        .get(&format!("/v1/missions/{id}/maps/plane/layers/{query}"))
        .await;
    assert_eq!(status, 200, "{query}: {v}");
    v
}

async fn risk_at(app: &TestApp, id: &str, pitch: f64) -> f64 {
    let (status, r) = app
        .post(
            &format!("/v1/missions/{id}/risk"),
            &json!({"index": "slip", "x": [[pitch]], "y_threshold": 0.3, "p_threshold": 0.5}),
        )
        .await;
    assert_eq!(status, 200, "{r}");
    f(&r["points"][0]["p_risk"])
}

#[tokio::test]
async fn layers_are_the_planes_geometry_and_the_missions_current_predictive() {
    let dir = fresh_dir("map-layers");
    let app = spawn_app(dir.clone(), true).await;
    let id = app.tour_mission("layers").await;
    let r = app
        .client
        .put(format!("{}/v1/maps/plane", app.base))
        .json(&plane())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 201);

    let climb = 0.1f64.atan().to_degrees();
    let east = layer(&app, &id, "pitch?heading=2").await;
    assert_eq!(
        (east["rows"].as_u64(), east["cols"].as_u64()),
        (Some(6), Some(8))
    );
    assert_eq!((f(&east["origin_x"]), f(&east["origin_y"])), (100.0, 200.0));
    assert_eq!(east["unit"], "deg");
    for row in values(&east) {
        for v in &row[..COLS - 1] {
            assert!((v.unwrap() - climb).abs() < 1e-5, "{v:?} vs {climb}");
        }
        assert_eq!(row[COLS - 1], None, "no move east off the map");
    }
    // The largest over a cell's moves: the climb east, or level ground
    // on the east edge.
    let steepest = values(&layer(&app, &id, "pitch").await);
    assert!((steepest[2][3].unwrap() - climb).abs() < 1e-5);
    assert_eq!(steepest[2][COLS - 1], Some(0.0));
    // Heading north, the plane rises to the right: its whole slope is
    // roll; heading east, none.
    let roll = values(&layer(&app, &id, "roll?heading=0").await);
    assert!((roll[3][4].unwrap() - climb).abs() < 1e-5);
    assert!(
        values(&layer(&app, &id, "roll?heading=2").await)[3][4]
            .unwrap()
            .abs()
            < 1e-9
    );

    // P(unsafe) of the climb east is `risk`'s at its pitch (to the pitch
    // bins' interpolation); a descent is safe.
    let p = layer(&app, &id, "p_unsafe?heading=2&y_threshold=0.3").await;
    assert_eq!(p["models"][0]["slip_version"], 1);
    let expected = risk_at(&app, &id, climb).await;
    let got = values(&p)[1][1].unwrap();
    assert!((got - expected).abs() < 1e-3, "{got} vs risk's {expected}");
    let down = values(&layer(&app, &id, "p_unsafe?heading=6").await);
    assert_eq!(down[1][1], Some(0.0));

    // Time per metre is 1 / (speed (1 - slip)) on the climb and 1 / speed
    // down it; energy is power times time.
    let slip = values(&layer(&app, &id, "slip?heading=2").await)[0][0].unwrap();
    let time = values(&layer(&app, &id, "time?heading=2&speed_m_s=0.05").await)[0][0].unwrap();
    assert!(
        (time - 1.0 / (0.05 * (1.0 - slip))).abs() < 1e-4 * time,
        "{time} {slip}"
    );
    let back = values(&layer(&app, &id, "time?heading=6&speed_m_s=0.05").await)[0][1].unwrap();
    assert!((back - 20.0).abs() < 1e-4);
    let power = values(&layer(&app, &id, "power?heading=2").await)[0][0].unwrap();
    let energy = values(&layer(&app, &id, "energy?heading=2").await)[0][0].unwrap();
    assert!(power > 0.0);
    assert!(
        (energy - power * time).abs() < 1e-4 * energy,
        "{energy} vs {power} x {time}"
    );

    // A window: its place and extent.
    let w = layer(&app, &id, "pitch?heading=2&row=2&col=5&rows=3").await;
    assert_eq!((w["rows"].as_u64(), w["cols"].as_u64()), (Some(3), Some(3)));
    assert_eq!((f(&w["origin_x"]), f(&w["origin_y"])), (110.0, 196.0));

    // A new model version answers with new values: `risk`'s again.
    let (status, v) = app
        .post(
            &format!("/v1/missions/{id}/samples"),
            &json!({"samples": demo_rows("rough_sand", 9.0)}),
        )
        .await;
    assert_eq!(status, 200, "{v}");
    app.wait_ready(&id, "slip", 2).await;
    let p = layer(&app, &id, "p_unsafe?heading=2&y_threshold=0.3").await;
    assert_eq!(p["models"][0]["slip_version"], 2);
    let expected = risk_at(&app, &id, climb).await;
    let got = values(&p)[1][1].unwrap();
    assert!(
        (got - expected).abs() < 1e-3,
        "{got} vs risk's {expected} after the retrain"
    );

    // A PNG of 16 px cells, padded to its legend's width, the legend below.
    let r = app
        .client
        .get(format!(
            "{}/v1/missions/{id}/maps/plane/layers/p_unsafe?format=png",
            app.base
        ))
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()["content-type"], "image/png");
    let bytes = r.bytes().await.unwrap();
    let reader = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap();
    assert_eq!(
        (reader.info().width, reader.info().height),
        (160, 6 * 16 + 36)
    );
    // A GeoTIFF of the same grid, NaN off the map.
    let r = app
        .client
        .get(format!(
            "{}/v1/missions/{id}/maps/plane/layers/pitch?heading=2&format=geotiff",
            app.base
        ))
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()["content-type"], "image/tiff");
    let bytes = r.bytes().await.unwrap();
    let mut decoder = tiff::decoder::Decoder::new(std::io::Cursor::new(bytes)).unwrap();
    assert_eq!(decoder.dimensions().unwrap(), (COLS as u32, ROWS as u32));
    let tiff::decoder::DecodingResult::F32(band) = decoder.read_image().unwrap() else {
        panic!("a float band");
    };
    assert!((f64::from(band[0]) - climb).abs() < 1e-5);
    assert!(band[COLS - 1].is_nan());

    // Refused, naming what is wrong; an unknown map is not found.
    for (query, field) in [
        ("slope", "layer"),
        ("slip?heading=8", "heading"),
        ("slip?format=jpeg", "format"),
        ("slip?rows=7", "rows"),
        ("slip?speed_m_s=0", "speed_m_s"),
    ] {
        let (status, problem) = app
            .get(&format!("/v1/missions/{id}/maps/plane/layers/{query}"))
            .await;
        assert_eq!(
            (status, problem["field"].as_str()),
            (400, Some(field)),
            "{query}: {problem}"
        );
    }
    let (status, _) = app
        .get(&format!("/v1/missions/{id}/maps/nowhere/layers/slip"))
        .await;
    assert_eq!(status, 404);
    let (status, _) = app
        .get(&format!("/v1/missions/{id}/maps/plane/layers/slip?zoom=2"))
        .await;
    assert_eq!(status, 400, "an unknown parameter");
}
