//! Spawning the app and talking to it.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use serde_json::Value;
use travd::app::{RunningApp, ServeConfig, start};

use crate::scratch::ScratchDir;

/// A running app with its store directory and a client.
pub struct TestApp {
    pub app: Option<RunningApp>,
    pub base: String,
    pub client: reqwest::Client,
}

/// A fresh, unique store directory, removed when dropped.
pub fn fresh_dir(tag: &str) -> ScratchDir {
    ScratchDir::new(&format!("api-{tag}"))
}

/// Whether a reply is an event stream, whose body never ends: its status
/// is the answer.
pub fn is_event_stream(r: &reqwest::Response) -> bool {
    r.headers()
        .get("content-type")
        .is_some_and(|v| v.as_bytes().starts_with(b"text/event-stream"))
}

/// A REST client; reqwest needs a rustls provider even for plain HTTP.
pub fn http_client() -> reqwest::Client {
    travd::api::tls::install_default_provider();
    reqwest::Client::new()
}

/// Starts the app on an ephemeral port over `data_dir`.
pub async fn spawn_app(data_dir: PathBuf, demo: bool) -> TestApp {
    spawn_app_with(data_dir, demo, vec![]).await
}

/// Starts the app with API tokens.
pub async fn spawn_app_with(
    data_dir: PathBuf,
    demo: bool,
    tokens: Vec<travd::api::auth::TokenConfig>,
) -> TestApp {
    spawn_app_sized(data_dir, demo, tokens, Default::default()).await
}

/// Starts the app with API tokens and size settings.
pub async fn spawn_app_sized(
    data_dir: PathBuf,
    demo: bool,
    tokens: Vec<travd::api::auth::TokenConfig>,
    capacity: travd::app::Capacity,
) -> TestApp {
    let config = ServeConfig {
        demo,
        tokens,
        capacity,
        ..ServeConfig::for_tests(data_dir)
    };
    let app = start(&config).await.expect("app starts");
    let base = format!("http://{}", app.http);
    TestApp {
        app: Some(app),
        base,
        client: http_client(),
    }
}

impl TestApp {
    /// The README tour's mission, named `name`: the paper's four sources,
    /// the demo's rough-sand samples under 5 degrees, its slip and power
    /// models trained. Returns its id.
    pub async fn tour_mission(&self, name: &str) -> String {
        let (status, m) = self
            .post(
                "/v1/missions",
                &serde_json::json!({"name": name,
                    "sources": ["compacted_sand", "small_rocks", "gravel", "bedrock"]}),
            )
            .await;
        assert_eq!(status, 201, "{m}");
        let id = m["id"].as_str().unwrap().to_string();
        let (status, v) = self
            .post(
                &format!("/v1/missions/{id}/samples"),
                &serde_json::json!({"samples": demo_rows("rough_sand", 5.0)}),
            )
            .await;
        assert_eq!(status, 200, "{v}");
        self.wait_ready(&id, "slip", 1).await;
        self.wait_ready(&id, "power", 1).await;
        id
    }

    pub async fn get(&self, path: &str) -> (u16, Value) {
        let r = self
            .client
            .get(format!("{}{path}", self.base))
            .send()
            .await
            .expect("request");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    pub async fn post(&self, path: &str, body: &Value) -> (u16, Value) {
        let r = self
            .client
            .post(format!("{}{path}", self.base))
            .json(body)
            .send()
            .await
            .expect("request");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// Creates an empty source domain (`PUT`), as posting samples needs.
    pub async fn create_domain(&self, name: &str) {
        let r = self
            .client
            .put(format!("{}/v1/domains/{name}", self.base))
            .json(&serde_json::json!({}))
            .send()
            .await
            .expect("request");
        assert_eq!(r.status().as_u16(), 200, "PUT domain {name}");
    }

    pub async fn post_csv(&self, path: &str, csv: &str) -> (u16, Value) {
        let r = self
            .client
            .post(format!("{}{path}", self.base))
            .header("content-type", "text/csv")
            .body(csv.to_string())
            .send()
            .await
            .expect("request");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// Polls a mission model until it is ready (or fails the test).
    pub async fn wait_ready(&self, mission: &str, index: &str, min_version: u64) -> Value {
        self.wait_model(mission, index, |v| {
            v["version"].as_u64().unwrap() >= min_version
        })
        .await
    }

    /// Polls a mission model until it is ready on exactly `n` samples.
    pub async fn wait_trained_on(&self, mission: &str, index: &str, n: usize) -> Value {
        self.wait_model(mission, index, |v| {
            v["trained_on"].as_u64() == Some(n as u64)
        })
        .await
    }

    async fn wait_model(&self, mission: &str, index: &str, done: impl Fn(&Value) -> bool) -> Value {
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let (status, v) = self
                .get(&format!(
                    "/v1/missions/{mission}/models/{index}?with_data=true"
                ))
                .await;
            assert_eq!(status, 200, "{v}");
            if v["status"] == "ready" && done(&v) {
                return v;
            }
            assert!(v["status"] != "failed", "training failed: {v}");
            assert!(Instant::now() < deadline, "model never became ready: {v}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    /// The operations port's base URL.
    pub fn ops_base(&self) -> String {
        format!("http://{}", self.app.as_ref().unwrap().ops)
    }

    pub async fn stop(&mut self) {
        if let Some(app) = self.app.take() {
            app.stop().await.expect("clean stop");
        }
    }
}

/// Rows of the demo library's `domain` below `max_pitch`, as JSON samples.
pub fn demo_rows(domain: &str, max_pitch: f64) -> Vec<Value> {
    let samples = travd::samples::csv::parse_samples(travd::app::DEMO_LIBRARY).unwrap();
    samples
        .into_iter()
        .filter(|s| s.domain == domain && !s.anchor && s.pitch_deg < max_pitch)
        .map(|s| serde_json::to_value(s).unwrap())
        .collect()
}

/// The served OpenAPI document.
pub fn openapi() -> Value {
    serde_json::to_value(travd::api::rest::openapi_document()).expect("the document serialises")
}

/// Checks `value` against the document's schema `name`: types, required
/// properties, enums, bounds and array items, following `$ref`s. Enough of
/// JSON Schema to catch a response that drifted from the document.
pub fn assert_schema(doc: &Value, name: &str, value: &Value) {
    let schema = doc["components"]["schemas"][name].clone();
    assert!(schema.is_object(), "no schema {name}");
    if let Err(why) = check(doc, &schema, value, name) {
        panic!("{why}");
    }
}

/// Whether `value` satisfies `schema` (the subset of JSON Schema the
/// document uses: `$ref`, types, enums, bounds, required and additional
/// properties, items, `oneOf` with exactly one match); why not if not.
fn check(doc: &Value, schema: &Value, value: &Value, at: &str) -> Result<(), String> {
    if let Some(r) = schema["$ref"].as_str() {
        let name = r.rsplit('/').next().unwrap();
        return check(doc, &doc["components"]["schemas"][name], value, at);
    }
    if let Some(options) = schema["oneOf"].as_array() {
        let matched = options
            .iter()
            .filter(|s| check(doc, s, value, at).is_ok())
            .count();
        if matched != 1 {
            return Err(format!(
                "{at}: {value} matches {matched} of oneOf's schemas, not one"
            ));
        }
    }
    let types: Vec<&str> = match &schema["type"] {
        Value::String(t) => vec![t.as_str()],
        Value::Array(ts) => ts.iter().filter_map(|t| t.as_str()).collect(),
        _ => vec![],
    };
    let type_ok = types.is_empty()
        || types.iter().any(|t| match *t {
            "object" => value.is_object(),
            "array" => value.is_array(),
            "string" => value.is_string(),
            "number" => value.is_number(),
            "integer" => value.is_u64() || value.is_i64(),
            "boolean" => value.is_boolean(),
            "null" => value.is_null(),
            _ => false,
        });
    if !type_ok {
        return Err(format!("{at}: {value} is not {types:?}"));
    }
    if let Some(options) = schema["enum"].as_array()
        && !options.contains(value)
    {
        return Err(format!("{at}: {value} not in {options:?}"));
    }
    if let Some(v) = value.as_f64() {
        if let Some(min) = schema["minimum"].as_f64()
            && v < min
        {
            return Err(format!("{at}: {v} < {min}"));
        }
        if let Some(max) = schema["maximum"].as_f64()
            && v > max
        {
            return Err(format!("{at}: {v} > {max}"));
        }
    }
    if let Some(object) = value.as_object() {
        for key in schema["required"].as_array().into_iter().flatten() {
            let key = key.as_str().unwrap();
            if !object.contains_key(key) {
                return Err(format!("{at}: lacks {key}: {value}"));
            }
        }
        let props = schema["properties"].as_object();
        for (key, v) in object {
            match props.and_then(|p| p.get(key)) {
                Some(s) => check(doc, s, v, &format!("{at}.{key}"))?,
                None => match schema.get("additionalProperties") {
                    Some(Value::Bool(false)) => {
                        return Err(format!("{at}: {key} is not allowed"));
                    }
                    Some(extra) if extra.is_object() => {
                        check(doc, extra, v, &format!("{at}.{key}"))?
                    }
                    _ => {}
                },
            }
        }
    }
    if let (Some(items), Some(list)) = (schema.get("items"), value.as_array()) {
        for (i, v) in list.iter().enumerate() {
            check(doc, items, v, &format!("{at}[{i}]"))?;
        }
    }
    Ok(())
}

/// Sends `request` as written over a bare socket to the REST port (HTTP
/// clients tidy what a hostile client need not: dot segments, methods,
/// Host); returns the status and the body.
pub async fn raw_http(app: &TestApp, request: &str) -> (u16, String) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut socket = tokio::net::TcpStream::connect(app.app.as_ref().unwrap().http)
        .await
        .unwrap();
    socket.write_all(request.as_bytes()).await.unwrap();
    let mut reply = String::new();
    socket.read_to_string(&mut reply).await.unwrap();
    let status = reply[9..12].parse().unwrap();
    let body = reply
        .split_once("\r\n\r\n")
        .map_or(String::new(), |(_, b)| b.to_string());
    (status, body)
}

/// A gRPC channel to the app.
pub async fn grpc_channel(app: &TestApp) -> tonic::transport::Channel {
    let grpc = app.app.as_ref().unwrap().grpc;
    tonic::transport::Endpoint::from_shared(format!("http://{grpc}"))
        .unwrap()
        .connect()
        .await
        .unwrap()
}

/// A sample as protobuf, from `rover`.
pub fn sample_pb(s: &travd::samples::Sample, rover: &str) -> travd::api::grpc_proto::v1::Sample {
    travd::api::grpc_proto::v1::Sample {
        rover: rover.into(),
        ..travd::api::grpc::sample_to(s)
    }
}

/// Polls a domain's reference GPR until it is fitted on the current data.
pub async fn wait_reference(app: &TestApp, domain: &str, index: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let (status, v) = app
            .get(&format!("/v1/domains/{domain}/models/{index}"))
            .await;
        assert_eq!(status, 200, "{v}");
        if v["status"] == "ready" && v["version"] == v["data_version"] {
            return v;
        }
        assert!(v["status"] != "failed", "fit failed: {v}");
        assert!(Instant::now() < deadline, "reference never fitted: {v}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// A JSON number, or a panic naming what was there instead.
pub fn number(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}
