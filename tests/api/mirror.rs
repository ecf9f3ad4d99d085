//! docs/api.md's REST <-> gRPC table, walked row by row: every row is done
//! over REST and over gRPC and both give the same answer. A row the test
//! does not know, or a row gone from that page, fails it.

use std::collections::BTreeSet;

use serde_json::{Value, json};
use travd::api::grpc::{record_to, sample_to};
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::domains_client::DomainsClient;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;
use travd::processing::VehicleProfile;
use travd::processing::synthetic::Traverse;
use travd::samples::Sample;

use crate::helpers::{TestApp, demo_rows, fresh_dir, grpc_channel, spawn_app, wait_reference};

type Channel = tonic::transport::Channel;

const PROFILE: &str = include_str!("../../data/example/rover.toml");

/// The first cells of docs/api.md's table under "| method and path | gRPC |".
fn readme_rows() -> Vec<(String, String)> {
    let readme = include_str!("../../docs/api.md");
    let mut rows = Vec::new();
    let mut lines = readme
        .lines()
        .skip_while(|l| !l.starts_with("| method and path | gRPC |"));
    lines.next();
    for line in lines.skip(1).take_while(|l| l.starts_with('|')) {
        let cells: Vec<&str> = line.split(" | ").collect();
        rows.push((
            cells[0].trim_start_matches("| ").to_string(),
            cells[1].to_string(),
        ));
    }
    rows
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

fn pb_samples(rows: &[Value]) -> Vec<pb::Sample> {
    rows.iter()
        .map(|r| sample_to(&serde_json::from_value::<Sample>(r.clone()).unwrap()))
        .collect()
}

async fn send(
    app: &TestApp,
    method: reqwest::Method,
    path: &str,
    body: Option<Value>,
) -> (u16, Value) {
    let mut r = app.client.request(method, format!("{}{path}", app.base));
    if let Some(b) = body {
        r = r.json(&b);
    }
    let r = r.send().await.unwrap();
    (r.status().as_u16(), r.json().await.unwrap_or(Value::Null))
}

fn climb() -> Vec<pb::TelemetryRecord> {
    let profile = VehicleProfile::from_toml(PROFILE).unwrap();
    let traverse = Traverse {
        pitch_deg: 3.0,
        roll_deg: 1.0,
        yaw_deg: 45.0,
        wheel_speed: 0.2,
        actual_speed: 0.18,
        duration_s: 6.0,
        point_noise_m: 0.01,
        points_per_cloud: 500,
        motors: vec![(24.0, 1.3), (24.0, 1.5)],
        seed: 3,
        origin: [0.0; 3],
    };
    traverse
        .records(&profile, 0.0)
        .iter()
        .map(record_to)
        .collect()
}

/// The same records as the REST body: the header line, then one record
/// per line.
fn telemetry_body(records: &[pb::TelemetryRecord]) -> String {
    let mut body = json!({"vehicle_toml": PROFILE}).to_string();
    for r in records {
        let record = travd::api::grpc::record_from(r.clone()).unwrap();
        body.push('\n');
        body.push_str(&serde_json::to_string(&record).unwrap());
    }
    body
}

async fn create_both(
    app: &TestApp,
    missions: &mut MissionsClient<Channel>,
    name: &str,
) -> (String, String) {
    let (status, rest) = send(
        app,
        reqwest::Method::POST,
        "/v1/missions",
        Some(json!({"name": name, "sources": ["gravel"], "indices": {"slip": {"lambda_threshold": 0.5}}})),
    )
    .await;
    assert_eq!(status, 201, "{rest}");
    let grpc = missions
        .create_mission(pb::CreateMissionRequest {
            name: name.into(),
            sources: Some(pb::SourceList {
                names: vec!["gravel".into()],
            }),
            indices: vec![pb::IndexSettings {
                index: "slip".into(),
                lambda_threshold: Some(0.5),
                learning: None,
            }],
            seed: 0,
            features: Vec::new(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(rest["sources"], json!(grpc.sources));
    assert_eq!(
        rest["indices"]["slip"]["lambda_threshold"],
        json!(grpc.indices[0].lambda_threshold)
    );
    assert_eq!(
        rest["indices"]["slip"]["learning"],
        json!(grpc.indices[0].learning)
    );
    (rest["id"].as_str().unwrap().to_string(), grpc.id)
}

#[tokio::test]
async fn every_row_of_the_readme_table_answers_alike_over_rest_and_grpc() {
    use reqwest::Method;
    let dir = fresh_dir("mirror");
    let app = spawn_app(dir.clone(), false).await;
    let channel = grpc_channel(&app).await;
    let mut domains = DomainsClient::new(channel.clone());
    let mut missions = MissionsClient::new(channel.clone());
    let mut done: BTreeSet<&str> = BTreeSet::new();

    // The library: gravel over REST, a twin over gRPC, same samples.
    let gravel = demo_rows("gravel", 12.0);
    const PUT: &str = "`PUT /v1/domains/{name}`";
    let anchor = json!({"pitch_deg": 0.0, "slip": 0.0});
    let (status, rest) = send(
        &app,
        Method::PUT,
        "/v1/domains/gravel",
        Some(json!({"description": "d", "anchors": [anchor]})),
    )
    .await;
    assert_eq!(status, 200, "{rest}");
    let grpc = domains
        .put_domain(pb::PutDomainRequest {
            name: "twin".into(),
            description: "d".into(),
            anchors: pb_samples(std::slice::from_ref(&anchor)),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        (
            rest["description"].as_str(),
            rest["anchors"].as_array().map(Vec::len)
        ),
        (Some("d"), Some(grpc.anchors.len()))
    );
    done.insert(PUT);

    const SAMPLES: &str = "`POST /v1/domains/{name}/samples`, `GET`";
    let (status, rest) = send(
        &app,
        Method::POST,
        "/v1/domains/gravel/samples",
        Some(json!({"samples": gravel})),
    )
    .await;
    assert_eq!(status, 200, "{rest}");
    let grpc = domains
        .append_domain_samples(pb::AppendDomainSamplesRequest {
            batch_id: String::new(),
            name: "twin".into(),
            samples: pb_samples(&gravel)
                .into_iter()
                .map(|s| pb::Sample {
                    domain: String::new(),
                    ..s
                })
                .collect(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(rest["total"], json!(grpc.total));
    let (_, rest) = send(&app, Method::GET, "/v1/domains/twin/samples", None).await;
    let grpc = domains
        .list_domain_samples(pb::DomainRef {
            name: "gravel".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        rest["samples"].as_array().map(Vec::len),
        Some(grpc.samples.len())
    );
    assert_eq!(grpc.samples.len(), gravel.len());
    done.insert(SAMPLES);

    const LIST: &str = "`GET /v1/domains`";
    let (_, rest) = send(&app, Method::GET, "/v1/domains", None).await;
    let grpc = domains
        .list_domains(pb::ListDomainsRequest {})
        .await
        .unwrap()
        .into_inner();
    let rest_names: Vec<&str> = rest
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["name"].as_str().unwrap())
        .collect();
    let grpc_names: Vec<&str> = grpc.domains.iter().map(|d| d.name.as_str()).collect();
    assert_eq!(
        (rest_names, rest[0]["n_samples"].as_u64()),
        (grpc_names, Some(grpc.domains[0].n_samples))
    );
    done.insert(LIST);

    const REFERENCE: &str = "`GET /v1/domains/{name}/models/{index}[?with_data=true]`";
    let rest = wait_reference(&app, "gravel", "slip").await;
    let grpc = domains
        .get_reference_model(pb::ReferenceModelRequest {
            name: "gravel".into(),
            index: "slip".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert!(
        close(
            rest["model"]["noise_variance"].as_f64().unwrap(),
            grpc.noise_variance
        ),
        "{rest} {grpc:?}"
    );
    assert!(close(
        rest["model"]["log_marginal_likelihood"].as_f64().unwrap(),
        grpc.log_marginal_likelihood
    ));
    assert_eq!(rest["data_version"], json!(grpc.data_version));
    done.insert(REFERENCE);

    const REFERENCE_CURVE: &str = "`GET /v1/domains/{name}/curve?index=slip&from=0&to=30&step=0.5`";
    let (status, rest) = send(
        &app,
        Method::GET,
        "/v1/domains/gravel/curve?index=slip&from=0&to=10&step=2.5",
        None,
    )
    .await;
    assert_eq!(status, 200, "{rest}");
    let grpc = domains
        .reference_curve(pb::ReferenceCurveRequest {
            name: "gravel".into(),
            index: "slip".into(),
            from: Some(0.0),
            to: Some(10.0),
            step: Some(2.5),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(grpc.points.len(), 5);
    for (r, g) in rest["points"].as_array().unwrap().iter().zip(&grpc.points) {
        assert!(
            close(r["mean"].as_f64().unwrap(), g.mean) && close(r["sd"].as_f64().unwrap(), g.sd)
        );
    }
    done.insert(REFERENCE_CURVE);

    const DELETE: &str = "`DELETE /v1/domains/{name}`";
    let (status, _) = send(&app, Method::PUT, "/v1/domains/scratch", Some(json!({}))).await;
    assert_eq!(status, 200);
    let (status, _) = send(&app, Method::DELETE, "/v1/domains/scratch", None).await;
    assert_eq!(status, 204);
    domains
        .delete_domain(pb::DomainRef {
            name: "twin".into(),
        })
        .await
        .unwrap();
    let (_, listed) = send(&app, Method::GET, "/v1/domains", None).await;
    assert_eq!(listed.as_array().map(Vec::len), Some(1), "{listed}");
    done.insert(DELETE);

    // Missions: one made over each transport, and a main one with a model.
    const MISSIONS: &str = "`POST /v1/missions`, `GET /v1/missions`, `GET /v1/missions/{id}`";
    let (rest_id, grpc_id) = create_both(&app, &mut missions, "twin climbs").await;
    let (main, _) = create_both(&app, &mut missions, "main").await;
    let (_, rest) = send(&app, Method::GET, "/v1/missions", None).await;
    let grpc = missions
        .list_missions(pb::ListMissionsRequest {})
        .await
        .unwrap()
        .into_inner();
    assert_eq!(rest.as_array().map(Vec::len), Some(grpc.missions.len()));
    let (_, rest) = send(&app, Method::GET, &format!("/v1/missions/{grpc_id}"), None).await;
    let grpc = missions
        .get_mission(pb::MissionRef {
            id: rest_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        (rest["name"].as_str(), rest["sources"].clone()),
        (Some(grpc.name.as_str()), json!(grpc.sources))
    );
    done.insert(MISSIONS);

    const MISSION_SAMPLES: &str = "`POST /v1/missions/{id}/samples`, `GET ?after=&limit=`";
    let target = demo_rows("rough_sand", 5.0);
    let (status, rest) = send(
        &app,
        Method::POST,
        &format!("/v1/missions/{rest_id}/samples"),
        Some(json!({"samples": target})),
    )
    .await;
    assert_eq!(status, 200, "{rest}");
    let grpc = missions
        .append_samples(pb::AppendSamplesRequest {
            batch_id: String::new(),
            mission_id: grpc_id.clone(),
            samples: pb_samples(&target),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(rest["total"], json!(grpc.total));
    let stream = tokio_stream::iter(vec![pb::AppendSamplesRequest {
        batch_id: String::new(),
        mission_id: main.clone(),
        samples: pb_samples(&target),
    }]);
    let streamed = missions.stream_samples(stream).await.unwrap().into_inner();
    assert_eq!(streamed.total, target.len() as u64);
    let (_, rest) = send(
        &app,
        Method::GET,
        &format!("/v1/missions/{grpc_id}/samples?limit=3"),
        None,
    )
    .await;
    let grpc = missions
        .list_samples(pb::ListSamplesRequest {
            mission_id: rest_id.clone(),
            after: None,
            limit: Some(3),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        (rest["total"].as_u64(), rest["next"].as_u64()),
        (Some(grpc.total), grpc.next)
    );
    assert_eq!(
        rest["samples"][2]["pitch_deg"].as_f64(),
        Some(grpc.samples[2].pitch_deg)
    );
    done.insert(MISSION_SAMPLES);

    const TELEMETRY: &str = "`POST /v1/missions/{id}/telemetry`";
    let records = climb();
    let r = app
        .client
        .post(format!("{}/v1/missions/{rest_id}/telemetry", app.base))
        .header("content-type", "application/x-ndjson")
        .body(telemetry_body(&records))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let rest: Value = r.json().await.unwrap();
    let mut first = pb::TelemetryMessage {
        mission_id: grpc_id.clone(),
        vehicle_toml: PROFILE.into(),
        ..Default::default()
    };
    first.records = records;
    let grpc = missions
        .stream_telemetry(tokio_stream::iter(vec![first]))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        (
            rest["windows"].as_u64(),
            rest["samples"].as_u64(),
            rest["total"].as_u64()
        ),
        (Some(grpc.windows), Some(grpc.samples), Some(grpc.total))
    );
    assert!(grpc.samples > 0, "{grpc:?}");
    done.insert(TELEMETRY);

    const MODEL: &str = "`GET /v1/missions/{id}/models/{index}[?with_data=true]`";
    let rest = app.wait_ready(&main, "slip", 1).await;
    let slip_model = pb::ModelRequest {
        mission_id: main.clone(),
        index: "slip".into(),
        with_data: false,
    };
    let grpc = missions
        .get_model(slip_model.clone())
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        (rest["version"].as_u64(), rest["trained_on"].as_u64()),
        (Some(grpc.version), Some(grpc.trained_on))
    );
    done.insert(MODEL);

    const EVENTS: &str = "`GET /v1/missions/{id}/events`";
    let r = app
        .client
        .get(format!("{}/v1/missions/{main}/events", app.base))
        .send()
        .await
        .unwrap();
    assert!(crate::helpers::is_event_stream(&r));
    let mut watch = missions.watch_model(slip_model).await.unwrap().into_inner();
    let current = watch.message().await.unwrap().unwrap();
    assert_eq!(current.version, grpc.version);
    drop(r);
    done.insert(EVENTS);

    const PREDICT: &str = "`POST /v1/missions/{id}/predict`";
    let x = [2.0, 9.0, 18.0];
    let grpc_points: Vec<pb::Point> = x.iter().map(|&p| pb::Point { x: vec![p] }).collect();
    let (status, rest) = send(
        &app,
        Method::POST,
        &format!("/v1/missions/{main}/predict"),
        Some(json!({"index": "slip", "x": x.map(|p| vec![p])})),
    )
    .await;
    assert_eq!(status, 200, "{rest}");
    let grpc = missions
        .predict(pb::PredictRequest {
            mission_id: main.clone(),
            index: "slip".into(),
            x: grpc_points.clone(),
            y_threshold: None,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    for (r, g) in rest["points"].as_array().unwrap().iter().zip(&grpc.points) {
        assert!(
            close(r["mean"].as_f64().unwrap(), g.mean)
                && close(r["variance"].as_f64().unwrap(), g.variance)
        );
        assert!(close(r["p_risk"].as_f64().unwrap(), g.p_risk.unwrap()));
    }
    done.insert(PREDICT);

    const RISK: &str = "`POST /v1/missions/{id}/risk`";
    let (status, rest) = send(&app, Method::POST, &format!("/v1/missions/{main}/risk"), Some(json!({"index": "slip", "x": x.map(|p| vec![p]), "y_threshold": 0.5, "p_threshold": 0.1, "cvar_alpha": 0.9}))).await;
    assert_eq!(status, 200, "{rest}");
    let grpc = missions
        .risk(pb::RiskRequest {
            mission_id: main.clone(),
            index: "slip".into(),
            x: grpc_points,
            y_threshold: 0.5,
            p_threshold: 0.1,
            cvar_alpha: Some(0.9),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    for (r, g) in rest["points"].as_array().unwrap().iter().zip(&grpc.points) {
        assert!(close(r["p_risk"].as_f64().unwrap(), g.p_risk) && r["label"] == g.label.as_str());
        assert!(close(r["cvar"].as_f64().unwrap(), g.cvar.unwrap()));
    }
    done.insert(RISK);

    const ROUTE: &str = "`POST /v1/missions/{id}/route`";
    let route = json!({"speed_m_s": 0.05, "samples": 4000, "segments": [{"length_m": 10.0, "pitch_deg": 8.0}, {"length_m": 10.0, "pitch_deg": 15.0, "terrain": [{"domain": "gravel", "probability": 0.5}, {"mission": main, "probability": 0.5}]}, {"length_m": 5.0, "pitch_deg": -4.0}]});
    let spec = pb::RouteSpec {
        segments: vec![
            pb::RouteSegment {
                length_m: 10.0,
                pitch_deg: 8.0,
                ..Default::default()
            },
            pb::RouteSegment {
                length_m: 10.0,
                pitch_deg: 15.0,
                terrain: vec![
                    pb::TerrainShare {
                        domain: "gravel".into(),
                        probability: Some(0.5),
                        ..Default::default()
                    },
                    pb::TerrainShare {
                        mission: main.clone(),
                        probability: Some(0.5),
                        ..Default::default()
                    },
                ],
                ..Default::default()
            },
            pb::RouteSegment {
                length_m: 5.0,
                pitch_deg: -4.0,
                ..Default::default()
            },
        ],
        speed_m_s: 0.05,
        samples: Some(4000),
        ..Default::default()
    };
    let (status, rest) = send(
        &app,
        Method::POST,
        &format!("/v1/missions/{main}/route"),
        Some(route.clone()),
    )
    .await;
    assert_eq!(status, 200, "{rest}");
    let grpc = missions
        .evaluate_route(pb::RouteRequest {
            mission_id: main.clone(),
            route: Some(spec.clone()),
        })
        .await
        .unwrap()
        .into_inner();
    let same_route = |r: &Value, g: &pb::RouteReply| {
        assert_eq!(r["p_safe"]["p"].as_f64(), g.p_safe.map(|e| e.p));
        assert_eq!(
            r["time_s"]["median"].as_f64(),
            g.time_s.and_then(|t| t.median)
        );
        assert_eq!(
            r["segments"].as_array().map(Vec::len),
            Some(g.segments.len())
        );
        for (r, g) in r["segments"].as_array().unwrap().iter().zip(&g.segments) {
            assert!(close(r["p_risk"].as_f64().unwrap(), g.p_risk));
            assert_eq!(r["slip"].is_null(), g.slip.is_none());
            assert_eq!(
                r["time_s"]["upper"].as_f64(),
                g.time_s.and_then(|t| t.upper)
            );
        }
    };
    same_route(&rest, &grpc);
    assert_eq!(
        grpc.segments[2].time_s.and_then(|t| t.median),
        Some(100.0),
        "5 m / 0.05 m/s"
    );
    done.insert(ROUTE);

    const COMPARE: &str = "`POST /v1/missions/{id}/routes:compare`";
    let (status, rest) = send(&app, Method::POST, &format!("/v1/missions/{main}/routes:compare"), Some(json!({"routes": [route, {"name": "flat", "speed_m_s": 0.05, "samples": 4000, "segments": [{"length_m": 25.0, "pitch_deg": 1.0}]}]}))).await;
    assert_eq!(status, 200, "{rest}");
    let flat = pb::RouteSpec {
        segments: vec![pb::RouteSegment {
            length_m: 25.0,
            pitch_deg: 1.0,
            ..Default::default()
        }],
        speed_m_s: 0.05,
        samples: Some(4000),
        ..Default::default()
    };
    let grpc = missions
        .compare_routes(pb::CompareRoutesRequest {
            mission_id: main.clone(),
            routes: vec![
                pb::NamedRoute {
                    name: None,
                    route: Some(spec),
                },
                pb::NamedRoute {
                    name: Some("flat".into()),
                    route: Some(flat),
                },
            ],
        })
        .await
        .unwrap()
        .into_inner();
    for (r, g) in rest["ranking"]
        .as_array()
        .unwrap()
        .iter()
        .zip(&grpc.ranking)
    {
        assert_eq!(
            (r["name"].as_str(), r["route"].as_u64()),
            (Some(g.name.as_str()), Some(g.route))
        );
    }
    assert_eq!(grpc.ranking[0].name, "flat");
    for (r, g) in rest["routes"].as_array().unwrap().iter().zip(&grpc.routes) {
        same_route(r, g);
    }
    done.insert(COMPARE);

    const CURVE: &str = "`GET /v1/missions/{id}/curve?index=slip&from=0&to=30&step=0.5`";
    let (status, rest) = send(
        &app,
        Method::GET,
        &format!("/v1/missions/{main}/curve?index=slip&from=0&to=20&step=5&components=true"),
        None,
    )
    .await;
    assert_eq!(status, 200, "{rest}");
    let grpc = missions
        .curve(pb::CurveRequest {
            mission_id: main.clone(),
            index: "slip".into(),
            from: Some(0.0),
            to: Some(20.0),
            step: Some(5.0),
            y_threshold: None,
            roll_deg: None,
            roughness_m: None,
            components: true,
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(grpc.points.len(), 5);
    for (r, g) in rest["points"].as_array().unwrap().iter().zip(&grpc.points) {
        assert!(close(r["mean"].as_f64().unwrap(), g.mean));
        let listed = r["components"].as_array().unwrap();
        assert!(!listed.is_empty());
        assert_eq!(listed.len(), g.components.len());
        for (rc, gc) in listed.iter().zip(&g.components) {
            assert!(close(rc["weight"].as_f64().unwrap(), gc.weight));
        }
    }
    done.insert(CURVE);

    const PROMOTE: &str = "`POST /v1/missions/{id}/promote`";
    let (status, rest) = send(
        &app,
        Method::POST,
        &format!("/v1/missions/{rest_id}/promote"),
        Some(json!({"domain": "from_rest"})),
    )
    .await;
    assert_eq!(status, 201, "{rest}");
    let grpc = missions
        .promote(pb::PromoteRequest {
            mission_id: grpc_id.clone(),
            domain: "from_grpc".into(),
            description: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        rest["description"]
            .as_str()
            .map(|d| d.replace("twin climbs", "")),
        Some(grpc.description.replace("twin climbs", ""))
    );
    let (_, library) = send(&app, Method::GET, "/v1/domains", None).await;
    let counts: Vec<u64> = library
        .as_array()
        .unwrap()
        .iter()
        .filter(|d| d["name"].as_str().unwrap().starts_with("from_"))
        .map(|d| d["n_samples"].as_u64().unwrap())
        .collect();
    assert_eq!(counts.len(), 2);
    assert_eq!(counts[0], counts[1], "{library}");
    done.insert(PROMOTE);

    const DOCUMENT: &str = "`GET /openapi.json`";
    let (status, doc) = send(&app, Method::GET, "/openapi.json", None).await;
    assert_eq!((status, doc["openapi"].as_str()), (200, Some("3.1.0")));
    let mut reflection =
        tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient::new(
            channel.clone(),
        );
    let request = tonic_reflection::pb::v1::ServerReflectionRequest {
        host: String::new(),
        message_request: Some(
            tonic_reflection::pb::v1::server_reflection_request::MessageRequest::ListServices(
                String::new(),
            ),
        ),
    };
    let mut replies = reflection
        .server_reflection_info(tokio_stream::iter(vec![request]))
        .await
        .unwrap()
        .into_inner();
    let listed = format!("{:?}", replies.message().await.unwrap().unwrap());
    assert!(
        listed.contains("travd.v1.Missions") && listed.contains("travd.v1.Domains"),
        "{listed}"
    );
    done.insert(DOCUMENT);

    const OPS: &str = "`GET /healthz`, `/readyz`, `/metrics` on the operations port (9090)";
    let health = app
        .client
        .get(format!("{}/healthz", app.ops_base()))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(health, "ok");
    let mut checker = tonic_health::pb::health_client::HealthClient::new(channel);
    let serving = checker
        .check(tonic_health::pb::HealthCheckRequest {
            service: "travd.v1.Missions".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        serving.status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );
    done.insert(OPS);

    const CHANGE: &str = "`PATCH /v1/missions/{id}`, `DELETE /v1/missions/{id}`";
    let (rest_id, grpc_id) = create_both(&app, &mut missions, "to correct").await;
    let (status, rest) = send(
        &app,
        Method::PATCH,
        &format!("/v1/missions/{rest_id}"),
        Some(json!({"name": "corrected", "sources": null,
                    "indices": {"slip": {"learning": "paper"}}})),
    )
    .await;
    assert_eq!(status, 200, "{rest}");
    let grpc = missions
        .update_mission(pb::UpdateMissionRequest {
            id: grpc_id.clone(),
            name: Some("corrected".into()),
            sources_change: Some(pb::update_mission_request::SourcesChange::LibrarySources(
                true,
            )),
            indices: vec![pb::IndexSettings {
                index: "slip".into(),
                lambda_threshold: None,
                learning: Some("paper".into()),
            }],
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        (
            rest["name"].as_str(),
            rest["default_sources"].as_bool(),
            rest["indices"]["slip"]["learning"].as_str(),
            rest["indices"]["slip"]["lambda_threshold"].as_f64(),
        ),
        (
            Some(grpc.name.as_str()),
            Some(grpc.default_sources),
            grpc.indices[0].learning.as_deref(),
            grpc.indices[0].lambda_threshold,
        )
    );
    assert_eq!(
        (rest["name"].as_str(), rest["default_sources"].as_bool()),
        (Some("corrected"), Some(true))
    );
    assert_eq!(rest["indices"]["slip"]["lambda_threshold"], 0.5, "kept");
    let (status, _) = send(
        &app,
        Method::DELETE,
        &format!("/v1/missions/{rest_id}"),
        None,
    )
    .await;
    assert_eq!(status, 204);
    missions
        .delete_mission(pb::MissionRef {
            id: grpc_id.clone(),
        })
        .await
        .unwrap();
    for id in [&rest_id, &grpc_id] {
        let (status, _) = send(&app, Method::GET, &format!("/v1/missions/{id}"), None).await;
        assert_eq!(status, 404, "{id}");
        let grpc = missions
            .get_mission(pb::MissionRef { id: id.clone() })
            .await
            .unwrap_err();
        assert_eq!(grpc.code(), tonic::Code::NotFound, "{id}");
    }
    done.insert(CHANGE);

    const MAPS: &str =
        "`GET /v1/maps`, `PUT /v1/maps/{name}`, `GET /v1/maps/{name}`, `DELETE /v1/maps/{name}`";
    // A ridge 3 m high down the middle of 11 x 21 cells of 2 m, a pass in
    // the top two rows, half of it gravel.
    let (rows, cols) = (11usize, 21usize);
    let height = |r: usize, c: usize| {
        let across = (c as f64 - 10.0).abs() / 4.0;
        if r < 2 {
            0.0
        } else {
            (3.0 * (1.0 - across)).max(0.0)
        }
    };
    let gravel = |_r: usize, c: usize| if c >= 10 { 0.5 } else { 0.0 };
    let grid = |f: &dyn Fn(usize, usize) -> f64| -> Vec<Vec<f64>> {
        (0..rows)
            .map(|r| (0..cols).map(|c| f(r, c)).collect())
            .collect()
    };
    let map_json = json!({"origin_x": 0.0, "origin_y": 22.0, "cell_size_m": 2.0,
        "elevation_m": grid(&height),
        "terrain": [{"domain": "gravel", "probability": grid(&gravel)},
                    {"probability": grid(&|r, c| 1.0 - gravel(r, c))}]});
    let flat = |f: &dyn Fn(usize, usize) -> f64| -> Vec<f64> { grid(f).concat() };
    let r = app
        .client
        .put(format!("{}/v1/maps/ridge-rest", app.base))
        .json(&map_json)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let rest: Value = r.json().await.unwrap();
    let grpc = domains
        .put_map(pb::PutMapRequest {
            name: "ridge-grpc".into(),
            origin_x: 0.0,
            origin_y: 22.0,
            cell_size_m: 2.0,
            cols: cols as u32,
            elevation_m: flat(&height),
            terrain: vec![
                pb::TerrainLayer {
                    domain: "gravel".into(),
                    probability: flat(&gravel),
                },
                pb::TerrainLayer {
                    domain: String::new(),
                    probability: flat(&|r, c| 1.0 - gravel(r, c)),
                },
            ],
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert!(grpc.created);
    let same_map = |r: &Value, g: &pb::MapSummary| {
        assert_eq!(r["rows"].as_u64(), Some(g.rows));
        assert_eq!(r["cols"].as_u64(), Some(g.cols));
        assert_eq!(r["max_elevation_m"].as_f64(), Some(g.max_elevation_m));
        assert_eq!(r["terrains"], json!(["gravel", null]));
        assert_eq!(g.terrains, ["gravel", ""]);
    };
    same_map(&rest, &grpc);
    let (_, rest) = send(&app, Method::GET, "/v1/maps/ridge-grpc", None).await;
    let grpc = domains
        .get_map(pb::MapRef {
            name: "ridge-rest".into(),
        })
        .await
        .unwrap()
        .into_inner();
    same_map(&rest, &grpc);
    let (_, rest) = send(&app, Method::GET, "/v1/maps", None).await;
    let grpc = domains
        .list_maps(pb::ListMapsRequest {})
        .await
        .unwrap()
        .into_inner();
    let names: Vec<&str> = grpc.maps.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["ridge-grpc", "ridge-rest"]);
    assert_eq!(rest.as_array().map(Vec::len), Some(2));
    done.insert(MAPS);

    const PLAN: &str = "`POST /v1/missions/{id}/plan`";
    let (status, rest) = send(
        &app,
        Method::POST,
        &format!("/v1/missions/{main}/plan"),
        Some(
            json!({"map": "ridge-grpc", "start": [1.0, 3.0], "goal": [41.0, 3.0],
            "speed_m_s": 0.05, "y_threshold": 0.3, "max_p_unsafe": 0.2, "samples": 4000}),
        ),
    )
    .await;
    assert_eq!(status, 200, "{rest}");
    let grpc = missions
        .plan(pb::PlanRequest {
            mission_id: main.clone(),
            map: "ridge-rest".into(),
            start_x: 1.0,
            start_y: 3.0,
            goal_x: 41.0,
            goal_y: 3.0,
            speed_m_s: 0.05,
            y_threshold: Some(0.3),
            max_p_unsafe: Some(0.2),
            samples: Some(4000),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(rest["within_budget"].as_bool(), Some(grpc.within_budget));
    let path: Vec<f64> = rest["path"]["coordinates"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
        .collect();
    assert_eq!(path, grpc.path_xy);
    assert_eq!(
        rest["evaluation"]["p_risk"].as_f64(),
        grpc.evaluation.as_ref().map(|e| e.p_risk)
    );
    assert_eq!(
        rest["front"].as_array().map(Vec::len),
        Some(grpc.front.len())
    );
    assert_eq!(
        rest["segments"].as_array().map(Vec::len),
        Some(grpc.segments.len())
    );
    done.insert(PLAN);

    const LAYER: &str = "`GET /v1/missions/{id}/maps/{name}/layers/{layer}`";
    let (status, rest) = send(
        &app,
        Method::GET,
        &format!(
            "/v1/missions/{main}/maps/ridge-rest/layers/p_unsafe?heading=2&y_threshold=0.3&rows=3"
        ),
        None,
    )
    .await;
    assert_eq!(status, 200, "{rest}");
    let grpc = missions
        .get_map_layer(pb::MapLayerRequest {
            mission_id: main.clone(),
            map: "ridge-grpc".into(),
            layer: "p_unsafe".into(),
            heading: Some(2),
            y_threshold: Some(0.3),
            rows: Some(3),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(rest["rows"].as_u64(), Some(grpc.rows));
    assert_eq!(rest["cols"].as_u64(), Some(grpc.cols));
    assert_eq!(rest["unit"].as_str(), Some(grpc.unit.as_str()));
    assert_eq!(rest["heading"].as_u64(), grpc.heading);
    let values: Vec<f64> = rest["values"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|row| row.as_array().unwrap().iter())
        .map(|v| v.as_f64().unwrap_or(f64::NAN))
        .collect();
    assert_eq!(values.len(), grpc.values.len());
    for (r, g) in values.iter().zip(&grpc.values) {
        // JSON carries each value at f32's shortest form.
        assert!(
            r.is_nan() && g.is_nan() || (r - g).abs() <= 1e-6 * g.abs().max(1e-3),
            "{r} vs {g}"
        );
    }
    assert_eq!(
        rest["models"].as_array().map(Vec::len),
        Some(grpc.models.len())
    );
    let png = missions
        .get_map_layer(pb::MapLayerRequest {
            mission_id: main.clone(),
            map: "ridge-grpc".into(),
            layer: "pitch".into(),
            format: Some("png".into()),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(png.media_type, "image/png");
    assert_eq!(&png.image[1..4], b"PNG");
    done.insert(LAYER);
    let (status, _) = send(&app, Method::DELETE, "/v1/maps/ridge-rest", None).await;
    assert_eq!(status, 204);
    domains
        .delete_map(pb::MapRef {
            name: "ridge-grpc".into(),
        })
        .await
        .unwrap();
    let gone = domains
        .get_map(pb::MapRef {
            name: "ridge-rest".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(gone.code(), tonic::Code::NotFound);

    const ADVICE: &str = "`POST /v1/missions/{id}/next-samples`";
    let (status, rest) = send(
        &app,
        Method::POST,
        &format!("/v1/missions/{main}/next-samples"),
        Some(
            json!({"index": "slip", "candidate_slopes": {"from": 0.0, "to": 12.0, "step": 1.0},
            "interest_points": [[15.0], [20.0]], "max_p_unsafe": 0.2, "count": 3}),
        ),
    )
    .await;
    assert_eq!(status, 200, "{rest}");
    let grpc = missions
        .suggest_samples(pb::SuggestSamplesRequest {
            mission_id: main.clone(),
            index: "slip".into(),
            candidate_slopes: Some(pb::SlopeRange {
                from: 0.0,
                to: 12.0,
                step: 1.0,
            }),
            interest_points: vec![pb::Point { x: vec![15.0] }, pb::Point { x: vec![20.0] }],
            max_p_unsafe: Some(0.2),
            count: Some(3),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(rest["model_version"].as_u64(), Some(grpc.model_version));
    assert_eq!(rest["safe_candidates"].as_u64(), Some(grpc.safe_candidates));
    assert_eq!(rest["interest_points"].as_u64(), Some(grpc.interest_points));
    let picks = rest["suggestions"].as_array().unwrap();
    assert_eq!(picks.len(), grpc.suggestions.len());
    assert!(!picks.is_empty(), "{rest}");
    for (r, g) in picks.iter().zip(&grpc.suggestions) {
        assert_eq!(r["x"], json!(g.x));
        for (field, value) in [
            ("score", g.score),
            ("information", g.information),
            ("variance_reduction", g.variance_reduction),
            ("p_risk", g.p_risk),
        ] {
            assert!(close(r[field].as_f64().unwrap(), value), "{field}: {r}");
        }
    }
    done.insert(ADVICE);

    let table: BTreeSet<String> = readme_rows().into_iter().map(|(rest, _)| rest).collect();
    let walked: BTreeSet<String> = done.iter().map(|s| s.to_string()).collect();
    assert_eq!(
        table, walked,
        "docs/api.md's table and the rows this test walks"
    );
    for (rest, grpc) in readme_rows() {
        assert!(
            !grpc.trim().is_empty() && !grpc.contains("only"),
            "row {rest} has no gRPC counterpart: {grpc:?}"
        );
    }
    let mut app = app;
    app.stop().await;
}

fn rust_files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn the_transports_import_nothing_from_the_store_and_docs_stay_in_the_repository() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    rust_files(&root.join("src/api"), &mut files);
    assert!(files.len() > 10, "{files:?}");
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        assert!(
            !text.contains("crate::store") && !text.contains("travd::store"),
            "{} reaches into the store",
            f.display()
        );
    }
    let mut everything = Vec::new();
    rust_files(&root.join("src"), &mut everything);
    everything.push(root.join("README.md"));
    everything.push(root.join("docs/method.md"));
    for f in &everything {
        let text = std::fs::read_to_string(f).unwrap();
        assert!(
            !text.contains("shared/docs") && !text.contains("../shared"),
            "{} refers to a path outside the repository",
            f.display()
        );
    }
}
