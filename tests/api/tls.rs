//! TLS on both listeners: a client trusting the CA is served, a plaintext
//! client and a client without the CA are not, the operations port stays
//! plaintext, and an unusable key stops the start. (gRPC over TLS with a
//! token is the rover example's test.)

use std::path::{Path, PathBuf};

use serde_json::Value;
use travd::api::tls::TlsFiles;
use travd::app::{AppError, ServeConfig, start};

use crate::helpers::{fresh_dir, http_client};
use crate::scratch::ScratchDir;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/tls")
        .join(name)
}

fn config(dir: &ScratchDir, key: &str) -> ServeConfig {
    ServeConfig {
        demo: true,
        training: travd::service::training_pool::TrainingPolicy {
            jobs: 1,
            ..Default::default()
        },
        tls: Some(TlsFiles {
            cert: fixture("server.pem"),
            key: fixture(key),
        }),
        ..ServeConfig::for_tests(dir.to_path_buf())
    }
}

#[tokio::test]
async fn rest_answers_https_to_a_client_that_trusts_the_ca_and_only_to_it() {
    let dir = fresh_dir("tls");
    let app = start(&config(&dir, "server.key")).await.unwrap();
    travd::api::tls::install_default_provider();
    let ca = reqwest::Certificate::from_pem(&std::fs::read(fixture("ca.pem")).unwrap()).unwrap();
    let trusting = reqwest::Client::builder()
        .tls_certs_only([ca])
        .build()
        .unwrap();
    let reply = trusting
        .get(format!("https://{}/v1/domains", app.http))
        .send()
        .await
        .unwrap();
    assert_eq!(reply.status(), 200);
    let domains: Value = reply.json().await.unwrap();
    let names: Vec<&str> = domains
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["name"].as_str().unwrap())
        .collect();
    assert_eq!(names.len(), 9, "the demo library over TLS: {names:?}");

    let plain = http_client();
    let e = plain
        .get(format!("http://{}/v1/domains", app.http))
        .send()
        .await;
    assert!(e.is_err(), "plaintext HTTP to the TLS port: {e:?}");
    let untrusting = reqwest::Client::builder()
        .tls_certs_only([])
        .build()
        .unwrap();
    let e = untrusting
        .get(format!("https://{}/v1/domains", app.http))
        .send()
        .await;
    assert!(e.is_err(), "a client that does not trust the CA: {e:?}");

    let health = plain
        .get(format!("http://{}/healthz", app.ops))
        .send()
        .await
        .unwrap();
    assert_eq!(health.status(), 200, "operations stay plaintext for probes");
    app.stop().await.unwrap();
}

#[tokio::test]
async fn an_unusable_key_stops_the_start_and_names_the_file() {
    let dir = fresh_dir("tls-bad");
    // The CA's certificate file given as the key: no private key in it.
    let bad = ServeConfig {
        tls: Some(TlsFiles {
            cert: fixture("server.pem"),
            key: fixture("ca.pem"),
        }),
        capacity: Default::default(),
        limits: Default::default(),
        ..config(&dir, "server.key")
    };
    match start(&bad).await {
        Err(AppError::Tls(e)) => assert!(e.to_string().contains("ca.pem"), "{e}"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("started with a certificate for a key"),
    }
}
