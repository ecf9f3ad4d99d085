//! The dashboard in a real browser: headless Chromium (Debian's package,
//! installed by `tests/browser/run.sh`) loads `/` for a mission this test
//! made, the curves, risk, lam bars, route profile and a plan clicked on
//! the demo map carry exactly the values the REST API returns, and samples
//! streamed over gRPC bring a new model version onto the page (and plan
//! again) without a reload. The service runs with tokens, as
//! deployed: the page asks for one and the operator gives a read token. A
//! screenshot is saved.
//!
//! Run with `bash tests/browser/run.sh` (`.ci/run` does).

mod cdp;

use std::collections::BTreeMap;
use std::time::Duration;

use serde_json::{Value, json};
use travd::api::auth::{TokenConfig, hash_token};
use travd::api::grpc::sample_to;
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;
use travd::app::{DEMO_LIBRARY, ServeConfig, start};
use travd::samples::Sample;
use travd::samples::csv::{parse_samples, write_samples};

use cdp::{Browser, chromium};

/// Gentle-slope rough-sand samples of the demo library, split in two: the
/// first batch trains version 1, the second is streamed while the page
/// watches.
fn mission_samples() -> (Vec<Sample>, Vec<Sample>) {
    let rows: Vec<Sample> = parse_samples(DEMO_LIBRARY)
        .unwrap()
        .into_iter()
        .filter(|s| s.domain == "rough_sand" && !s.anchor && s.pitch_deg < 8.0)
        .collect();
    assert!(rows.len() >= 12, "{} rough-sand samples", rows.len());
    let half = rows.len() / 2;
    (rows[..half].to_vec(), rows[half..].to_vec())
}

fn numbers(list: &Value) -> Vec<f64> {
    list.as_str()
        .unwrap_or_else(|| panic!("a data attribute, got {list}"))
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect()
}

/// Page values are JavaScript's shortest round-trip decimals of the same
/// doubles: equal, not merely close.
fn assert_same(page: &[f64], api: &[f64], what: &str) {
    assert_eq!(page.len(), api.len(), "{what}: point count");
    for (i, (p, a)) in page.iter().zip(api).enumerate() {
        assert!(p == a, "{what}[{i}]: page {p}, API {a}");
    }
}

/// A number the page keeps on an index's weight chart (`data-<key>`).
async fn weight_bars_number(browser: &mut Browser, index: &str, key: &str) -> Value {
    browser
        .eval(&format!(
            "Number(document.querySelector('#bars-{index} figure.weight-bars').dataset.{key})"
        ))
        .await
}

const ADMIN: &str = "browser-test-admin";
const READ: &str = "browser-test-read";

struct Api {
    base: String,
    client: reqwest::Client,
}

impl Api {
    async fn get(&self, path: &str) -> Value {
        let r = self
            .client
            .get(format!("{}{path}", self.base))
            .bearer_auth(ADMIN)
            .send()
            .await
            .unwrap();
        assert!(r.status().is_success(), "GET {path}: {}", r.status());
        r.json().await.unwrap()
    }

    /// POSTs `body` with the dashboard's read token, as the page does.
    async fn post_read(&self, path: &str, body: &Value) -> Value {
        let r = self
            .client
            .post(format!("{}{path}", self.base))
            .bearer_auth(READ)
            .json(body)
            .send()
            .await
            .unwrap();
        assert!(r.status().is_success(), "POST {path}: {}", r.status());
        r.json().await.unwrap()
    }

    /// Polls until the model is ready, at `version` or later, trained on
    /// `samples` (any number when `None`).
    async fn ready_model(
        &self,
        mission: &str,
        index: &str,
        version: u64,
        samples: Option<u64>,
    ) -> Value {
        for _ in 0..600 {
            let m = self
                .get(&format!("/v1/missions/{mission}/models/{index}"))
                .await;
            if m["status"] == "ready"
                && m["version"].as_u64() >= Some(version)
                && samples.is_none_or(|n| m["trained_on"].as_u64() == Some(n))
            {
                return m;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        panic!("{mission} {index}: no version {version} on {samples:?} samples within 120 s");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs Chromium: run tests/browser/run.sh"]
async fn the_dashboard_shows_what_the_api_says_and_follows_new_versions() {
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser");
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let app = start(&ServeConfig {
        demo: true,
        tokens: vec![
            TokenConfig {
                name: "control".into(),
                sha256: hash_token(ADMIN),
                scopes: vec!["admin".into()],
            },
            TokenConfig {
                name: "dashboard".into(),
                sha256: hash_token(READ),
                scopes: vec!["read".into()],
            },
        ],
        ..ServeConfig::for_tests(out.join("store"))
    })
    .await
    .unwrap();
    travd::api::tls::install_default_provider();
    let api = Api {
        base: format!("http://{}", app.http),
        client: reqwest::Client::new(),
    };

    // A mission on rough sand from three sources; the page is opened before
    // any sample, then the first half arrives over REST.
    let (first, second) = mission_samples();
    let created = api
        .client
        .post(format!("{}/v1/missions", api.base))
        .bearer_auth(ADMIN)
        .json(&json!({"name": "browser climb", "sources": ["gravel", "bedrock", "compacted_sand"]}))
        .send()
        .await
        .unwrap();
    assert_eq!(created.status(), 201);
    let mission = created.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    // A small map beside the demo's crater rim: a knoll 3 m high, 24 x 24
    // cells of 2 m, all of the mission's surface (a plan on it is quick in
    // the test build).
    let knoll: Vec<Vec<f64>> = (0..24)
        .map(|r| {
            (0..24)
                .map(|c| {
                    let d = (r as f64 - 11.5).hypot(c as f64 - 11.5);
                    (3.0 * (1.0 - d / 6.0)).max(0.0)
                })
                .collect()
        })
        .collect();
    let stored = api
        .client
        .put(format!("{}/v1/maps/knoll", api.base))
        .bearer_auth(ADMIN)
        .json(&json!({"origin_x": 0.0, "origin_y": 48.0, "cell_size_m": 2.0, "elevation_m": knoll}))
        .send()
        .await
        .unwrap();
    assert_eq!(stored.status(), 201);
    let mut browser = Browser::launch(&chromium(), out.join("profile")).await;
    browser
        .navigate(&format!("{}/?mission={mission}", api.base))
        .await;
    // The API needs a token: the page asks, the operator gives a read one.
    browser
        .wait_for(
            "!document.getElementById('token-form').hidden",
            Duration::from_secs(30),
        )
        .await;
    browser
        .eval(&format!(
            "document.getElementById('token').value = '{READ}'; \
             document.getElementById('token-form').requestSubmit(); true"
        ))
        .await;
    // The 401 that made the page ask is the only error expected.
    assert!(
        browser.errors.iter().all(|e| e.contains("401")),
        "{:?}",
        browser.errors
    );
    browser.errors.clear();
    browser
        .wait_for(
            "document.body.dataset.loaded === 'true' \
             && document.querySelectorAll('#library-charts path.mean').length === 18",
            Duration::from_secs(60),
        )
        .await;

    // Opened before the rover has sent anything: no model yet, said so.
    let waiting = browser
        .eval("document.getElementById('curve-slip').textContent")
        .await;
    assert!(
        waiting.as_str().is_some_and(|t| t.contains("no model yet")),
        "{waiting}"
    );
    browser.eval("window.notReloaded = true").await;
    browser
        .wait_for(
            "document.getElementById('live').textContent === 'live'",
            Duration::from_secs(10),
        )
        .await;
    let stored = api
        .client
        .post(format!("{}/v1/missions/{mission}/samples", api.base))
        .bearer_auth(ADMIN)
        .header("content-type", "text/csv")
        .body(write_samples(&first))
        .send()
        .await
        .unwrap();
    assert_eq!(stored.status(), 200);
    for index in ["slip", "power"] {
        api.ready_model(&mission, index, 1, Some(first.len() as u64))
            .await;
    }

    browser
        .wait_for(
            "window.notReloaded === true \
             && document.getElementById('version-slip').dataset.version === '1' \
             && document.getElementById('version-power').dataset.version === '1' \
             && document.querySelector('#curve-slip path.mean') !== null \
             && document.querySelector('#curve-power path.mean') !== null",
            Duration::from_secs(60),
        )
        .await;

    // Mission curves: mean and the 95% interval from the mixture quantiles.
    for index in ["slip", "power"] {
        let threshold = if index == "slip" {
            "&y_threshold=0.6"
        } else {
            ""
        };
        let curve = api
            .get(&format!(
                "/v1/missions/{mission}/curve?index={index}&from=0&to=40&step=0.5{threshold}"
            ))
            .await;
        let points = curve["points"].as_array().unwrap();
        let column = |f: &dyn Fn(&Value) -> f64| points.iter().map(f).collect::<Vec<f64>>();
        let drawn = browser
            .eval(&format!(
                "(() => {{ const m = document.querySelector('#curve-{index} path.mean'); \
                 const b = document.querySelector('#curve-{index} path.band'); \
                 return {{ mean: m.dataset.mean, x: m.dataset.x, version: m.dataset.modelVersion, \
                 lower: b.dataset.lower, upper: b.dataset.upper }}; }})()"
            ))
            .await;
        assert_eq!(drawn["version"], curve["model_version"].to_string());
        // The shaded zones are the runs of the points the API says are
        // extrapolated: beyond the library's steepest traverses there is one.
        let zones = browser
            .eval(&format!(
                "Array.from(document.querySelectorAll('#curve-{index} rect.zone-extrapolated')) \
                 .map((r) => [Number(r.dataset.from), Number(r.dataset.to)])"
            ))
            .await;
        assert_eq!(
            pairs(&zones),
            pairs(&extrapolated_runs(&curve)),
            "{index}: shaded zones"
        );
        assert!(
            !pairs(&zones).is_empty(),
            "{index}: nothing shaded up to 40 degrees"
        );
        assert_same(
            &numbers(&drawn["x"]),
            &column(&|p| p["x"][0].as_f64().unwrap()),
            "x",
        );
        assert_same(
            &numbers(&drawn["mean"]),
            &column(&|p| p["mean"].as_f64().unwrap()),
            &format!("{index} mean"),
        );
        assert_same(
            &numbers(&drawn["lower"]),
            &column(&|p| p["interval95"][0].as_f64().unwrap()),
            &format!("{index} 95% lower"),
        );
        assert_same(
            &numbers(&drawn["upper"]),
            &column(&|p| p["interval95"][1].as_f64().unwrap()),
            &format!("{index} 95% upper"),
        );
        if index == "slip" {
            let risk = browser
                .eval("document.querySelector('#risk-slip path.mean').dataset.p")
                .await;
            assert_same(
                &numbers(&risk),
                &column(&|p| p["p_risk"].as_f64().unwrap()),
                "p_risk",
            );
            // The suggested slopes are the advisor's for the page's request.
            let advice = api
                .post_read(
                    &format!("/v1/missions/{mission}/next-samples"),
                    &json!({"index": "slip", "candidate_slopes": {"from": 0, "to": 12, "step": 0.5},
                        "count": 3}),
                )
                .await;
            let drawn = browser
                .eval(
                    "(() => { const g = document.querySelector('#curve-slip g.suggested'); \
                     return { x: g.dataset.x, score: g.dataset.score, version: g.dataset.modelVersion, \
                     rings: g.querySelectorAll('circle').length }; })()",
                )
                .await;
            let picks = advice["suggestions"].as_array().unwrap();
            assert!(!picks.is_empty(), "{advice}");
            assert_eq!(drawn["rings"], picks.len(), "{drawn}");
            assert_eq!(drawn["version"], advice["model_version"].to_string());
            assert_same(
                &numbers(&drawn["x"]),
                &picks
                    .iter()
                    .map(|p| p["x"][0].as_f64().unwrap())
                    .collect::<Vec<_>>(),
                "suggested slopes",
            );
            assert_same(
                &numbers(&drawn["score"]),
                &picks
                    .iter()
                    .map(|p| p["score"].as_f64().unwrap())
                    .collect::<Vec<_>>(),
                "suggestion scores",
            );
        }
    }

    // The route profile: each segment's risk and energy as the API gives
    // them for the form's default route (same seed, same draws).
    browser
        .wait_for(
            "document.querySelector('#route-energy path.mean') !== null",
            Duration::from_secs(30),
        )
        .await;
    let route = api
        .post_read(
            &format!("/v1/missions/{mission}/route"),
            &json!({"speed_m_s": 0.05, "y_threshold": 0.6, "segments": [
            {"length_m": 40, "pitch_deg": 6}, {"length_m": 30, "pitch_deg": 12},
            {"length_m": 20, "pitch_deg": 15}, {"length_m": 25, "pitch_deg": -8}]}),
        )
        .await;
    let segments = route["segments"].as_array().unwrap();
    let drawn = browser
        .eval(
            "(() => ({ p: document.querySelector('#route-risk path.mean').dataset.p, \
             energy: document.querySelector('#route-energy path.mean').dataset.median, \
             route: document.getElementById('route-summary').dataset.pRisk }))()",
        )
        .await;
    assert_same(
        &numbers(&drawn["p"]),
        &segments
            .iter()
            .map(|s| s["p_risk"].as_f64().unwrap())
            .collect::<Vec<_>>(),
        "route p_risk",
    );
    assert_same(
        &numbers(&drawn["energy"]),
        &segments
            .iter()
            .map(|s| s["energy_j"]["median"].as_f64().unwrap())
            .collect::<Vec<_>>(),
        "route energy",
    );
    assert_same(
        &numbers(&drawn["route"]),
        &[route["p_risk"].as_f64().unwrap()],
        "route risk",
    );

    // The map: the demo's crater rim first, under the mission's P(unsafe)
    // layer; then the knoll, chosen, with start and goal clicked on it and
    // the plan drawn where the API puts it.
    let layer_shown = |name: &str| {
        format!(
            "(() => {{ const i = document.querySelector('#map-view img.layer'); \
             return i !== null && i.complete && i.naturalWidth > 0 \
             && i.alt === 'p_unsafe of map {name}'; }})()"
        )
    };
    browser
        .wait_for(&layer_shown("crater_rim"), Duration::from_secs(60))
        .await;
    browser
        .eval(
            "(() => { const s = document.getElementById('map-select'); s.value = 'knoll'; \
             s.dispatchEvent(new Event('change')); return true; })()",
        )
        .await;
    browser
        .wait_for(&layer_shown("knoll"), Duration::from_secs(60))
        .await;
    let crater = api.get("/v1/maps/knoll").await;
    let (cols, rows) = (
        crater["cols"].as_u64().unwrap(),
        crater["rows"].as_u64().unwrap(),
    );
    // The overlay covers the map part of the PNG, cell for cell.
    let overlay = browser
        .eval("(() => { const o = document.getElementById('map-overlay'); return [o.width.baseVal.value, o.height.baseVal.value]; })()")
        .await;
    let px = (512 / cols.max(rows)).clamp(1, 16) as f64;
    assert_eq!(
        pairs(&json!([overlay])),
        [[cols as f64 * px, rows as f64 * px]]
    );
    // West edge to east edge across the knoll (fractions of the map's width
    // and height).
    browser
        .eval(
            "(() => { const o = document.getElementById('map-overlay'); const b = o.getBoundingClientRect(); \
             const click = (fx, fy) => o.dispatchEvent(new MouseEvent('click', \
               { clientX: b.left + fx * b.width, clientY: b.top + fy * b.height, bubbles: true })); \
             click(0.05, 0.45); click(0.95, 0.45); \
             document.getElementById('plan-form').requestSubmit(); return true; })()",
        )
        .await;
    browser
        .wait_for(
            "document.getElementById('plan-summary').dataset.pRisk !== undefined",
            Duration::from_secs(60),
        )
        .await;
    let drawn = browser
        .eval(
            "(() => ({ request: document.getElementById('plan-summary').dataset.request, \
             risk: document.getElementById('plan-summary').dataset.pRisk, \
             path: document.querySelector('#map-overlay polyline.plan').dataset.coordinates, \
             front: Number(document.querySelector('#plan-front table.front').dataset.count) }))()",
        )
        .await;
    let request: Value = serde_json::from_str(drawn["request"].as_str().unwrap()).unwrap();
    assert_eq!(request["map"], "knoll");
    let plan = api
        .post_read(&format!("/v1/missions/{mission}/plan"), &request)
        .await;
    assert_same(
        &numbers(&drawn["path"]),
        &plan["path"]["coordinates"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
            .collect::<Vec<_>>(),
        "planned path",
    );
    assert_same(
        &numbers(&drawn["risk"]),
        &[plan["evaluation"]["p_risk"].as_f64().unwrap()],
        "plan risk",
    );
    assert_eq!(
        drawn["front"].as_u64(),
        plan["front"].as_array().map(|f| f.len() as u64)
    );
    assert!(plan["path"]["coordinates"].as_array().unwrap().len() > 10);

    // lam and weight bars: one per component, each the exported value.
    for index in ["slip", "power"] {
        let model = api
            .get(&format!("/v1/missions/{mission}/models/{index}"))
            .await;
        // Per source: total weight, and lam averaged by weight (the
        // posterior mean when a method spreads a source over several lam).
        let mut exported: BTreeMap<String, (f64, f64)> = BTreeMap::new();
        for c in model["model"]["components"].as_array().unwrap() {
            let (lambda, weight) = (c["lambda"].as_f64().unwrap(), c["weight"].as_f64().unwrap());
            let entry = exported
                .entry(c["source"].as_str().unwrap().to_string())
                .or_default();
            entry.0 += weight * lambda;
            entry.1 += weight;
        }
        for (weighted, weight) in exported.values_mut() {
            assert!(*weight > 0.0, "{index}: a source without weight");
            *weighted /= *weight;
        }
        assert!(exported.len() >= 3, "{index}: {exported:?}");
        let bars = |kind: &str| {
            format!(
                "Object.fromEntries([...document.querySelectorAll('#bars-{index} rect.bar-{kind}')]\
                 .map(r => [r.dataset.source, Number(r.dataset.value)]))"
            )
        };
        let lambdas = browser.eval(&bars("lambda")).await;
        let weights = browser.eval(&bars("weight")).await;
        for (source, (lambda, weight)) in &exported {
            let close =
                |page: &Value, api: f64| page.as_f64().is_some_and(|p| (p - api).abs() <= 1e-12);
            assert!(
                close(&lambdas[source], *lambda),
                "{index} lam {source}: page {}, API {lambda}",
                lambdas[source]
            );
            assert!(
                close(&weights[source], *weight),
                "{index} weight {source}: page {}, API {weight}",
                weights[source]
            );
        }
        assert_eq!(lambdas.as_object().unwrap().len(), exported.len());
        // The share no similar source carries, as exported.
        let dissimilar = weight_bars_number(&mut browser, index, "dissimilar").await;
        let api_dissimilar = model["model"]["dissimilar_weight"].as_f64().unwrap();
        assert!(
            dissimilar
                .as_f64()
                .is_some_and(|d| (d - api_dissimilar).abs() <= 1e-12),
            "{index} weight below lam_th: page {dissimilar}, API {api_dissimilar}"
        );
        // And the weight on noise grown beyond the mission's samples.
        let grown = weight_bars_number(&mut browser, index, "grownNoise").await;
        let api_grown = model["model"]["grown_noise_weight"].as_f64().unwrap();
        assert_eq!(
            grown.as_f64(),
            Some(api_grown),
            "{index} grown-noise weight"
        );
        let rows = browser
            .eval(&format!(
                "document.querySelectorAll('#history-{index} tr[data-version]').length"
            ))
            .await;
        assert_eq!(
            rows.as_u64(),
            Some(model["history"].as_array().unwrap().len() as u64)
        );
    }

    // The library: every surface's sample count and reference curves.
    let domains = api.get("/v1/domains").await;
    for d in domains.as_array().unwrap() {
        let name = d["name"].as_str().unwrap();
        let count = browser
            .eval(&format!(
                "document.querySelector('#library tr[data-domain=\"{name}\"] .n-samples').textContent"
            ))
            .await;
        assert_eq!(count, d["n_samples"].to_string(), "{name} sample count");
    }
    let reference = api
        .get("/v1/domains/gravel/curve?index=slip&from=0&to=40&step=0.5")
        .await;
    let drawn = browser
        .eval("document.querySelector('#library-charts path.mean[data-domain=\"gravel\"][data-index=\"slip\"]').dataset.mean")
        .await;
    assert_same(
        &numbers(&drawn),
        &reference["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["mean"].as_f64().unwrap())
            .collect::<Vec<_>>(),
        "gravel reference slip mean",
    );

    // Live: stream the second half over gRPC; the page, not reloaded, shows
    // the new sample count and a new version.
    let before = browser
        .eval("Number(document.getElementById('version-slip').dataset.version)")
        .await
        .as_u64()
        .unwrap();
    let mut grpc = MissionsClient::connect(format!("http://{}", app.grpc))
        .await
        .unwrap();
    let messages: Vec<pb::AppendSamplesRequest> = second
        .chunks(3)
        .map(|chunk| pb::AppendSamplesRequest {
            batch_id: String::new(),
            mission_id: mission.clone(),
            samples: chunk.iter().map(sample_to).collect(),
        })
        .collect();
    let mut request = tonic::Request::new(tokio_stream::iter(messages));
    request
        .metadata_mut()
        .insert("authorization", format!("Bearer {ADMIN}").parse().unwrap());
    let reply = grpc.stream_samples(request).await.unwrap().into_inner();
    let total = (first.len() + second.len()) as u64;
    assert_eq!(reply.total, total);
    // The page must follow every version up to the one on all samples.
    let trained = api
        .ready_model(&mission, "slip", before + 1, Some(total))
        .await;
    browser
        .wait_for(
            &format!(
                "window.notReloaded === true \
                 && document.getElementById('sample-count').textContent === '{total}' \
                 && document.getElementById('version-slip').dataset.version === '{}' \
                 && document.querySelector('#curve-slip path.mean').dataset.modelVersion === '{}'",
                trained["version"], trained["version"]
            ),
            Duration::from_secs(60),
        )
        .await;
    let samples_drawn = browser
        .eval("document.querySelector('#curve-slip g.samples').dataset.count")
        .await;
    assert_eq!(samples_drawn, total.to_string());
    // The suggestions are asked again of the new version.
    let suggested = browser
        .eval("document.querySelector('#curve-slip g.suggested').dataset.modelVersion")
        .await;
    assert_eq!(suggested, trained["version"].to_string());
    // The plan is made again under the new version.
    browser
        .wait_for(
            &format!(
                "document.getElementById('plan-summary').dataset.slipVersion === '{}'",
                trained["version"]
            ),
            Duration::from_secs(60),
        )
        .await;

    let shot = out.join("dashboard.png");
    browser.screenshot(&shot).await;
    let size = std::fs::metadata(&shot).unwrap().len();
    assert!(size > 20_000, "screenshot of {size} bytes");
    println!("screenshot: {}", shot.display());
    assert!(
        browser.errors.is_empty(),
        "errors in the page: {:?}",
        browser.errors
    );
    drop(browser);
    app.stop().await.unwrap();
}

/// The runs of consecutive extrapolated points of a curve, each as the
/// pitches of its first and last point.
fn extrapolated_runs(curve: &Value) -> Value {
    let pitch = |i: u64| curve["points"][i as usize]["x"][0].as_f64().unwrap();
    let positions: Vec<u64> = curve["extrapolated"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    let mut runs = Vec::new();
    let mut start = None;
    for (k, &i) in positions.iter().enumerate() {
        let first = *start.get_or_insert(i);
        if positions.get(k + 1) != Some(&(i + 1)) {
            runs.push(serde_json::json!([pitch(first), pitch(i)]));
            start = None;
        }
    }
    Value::Array(runs)
}

/// `[[from, to], ...]` as numbers (the page's JSON writes 40 where serde
/// writes 40.0).
fn pairs(v: &Value) -> Vec<[f64; 2]> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
        .collect()
}
