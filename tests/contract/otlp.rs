//! The optional span export: with `--otlp-endpoint` a collector receives
//! each request's span, named by the id the client sent and carrying its
//! route and status; the request is served as without it.

use std::time::{Duration, Instant};

use opentelemetry_proto::tonic::collector::trace::v1::ExportTraceServiceRequest;
use opentelemetry_proto::tonic::common::v1::{AnyValue, KeyValue, any_value::Value as Any};
use prost::Message;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpListener;
use tokio::sync::mpsc;

use crate::fresh_dir;
use crate::server::Server;

const ID: &str = "otlp-abc123";

/// A minimal OTLP/HTTP collector: answers every POST 200 and hands each
/// request body on, decoded.
async fn collector() -> (String, mpsc::UnboundedReceiver<ExportTraceServiceRequest>) {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("http://{}/v1/traces", listener.local_addr().unwrap());
    let (tx, rx) = mpsc::unbounded_channel();
    tokio::spawn(async move {
        loop {
            let Ok((socket, _)) = listener.accept().await else {
                return;
            };
            let tx = tx.clone();
            tokio::spawn(async move {
                let mut socket = BufReader::new(socket);
                loop {
                    let mut length = 0usize;
                    let mut line = String::new();
                    loop {
                        line.clear();
                        if socket.read_line(&mut line).await.unwrap_or(0) == 0 {
                            return;
                        }
                        if line == "\r\n" {
                            break;
                        }
                        if let Some((name, value)) = line.split_once(':')
                            && name.eq_ignore_ascii_case("content-length")
                        {
                            length = value.trim().parse().unwrap();
                        }
                    }
                    let mut body = vec![0; length];
                    socket.read_exact(&mut body).await.unwrap();
                    let _ = tx.send(ExportTraceServiceRequest::decode(body.as_slice()).unwrap());
                    let reply = "HTTP/1.1 200 OK\r\ncontent-type: application/x-protobuf\r\ncontent-length: 0\r\n\r\n";
                    socket.get_mut().write_all(reply.as_bytes()).await.unwrap();
                }
            });
        }
    });
    (url, rx)
}

fn attribute<'a>(attributes: &'a [KeyValue], key: &str) -> Option<&'a Any> {
    attributes
        .iter()
        .find(|a| a.key == key)
        .and_then(|a| a.value.as_ref())
        .and_then(|v: &AnyValue| v.value.as_ref())
}

#[tokio::test]
async fn with_an_otlp_endpoint_a_collector_receives_each_request_span_by_its_id() {
    travd::api::tls::install_default_provider();
    let (url, mut received) = collector().await;
    let dir = fresh_dir("otlp");
    let mut server = Server::start(&dir, &["--demo", "--otlp-endpoint", &url]);
    let client = reqwest::Client::new();
    server.wait_up(&client).await;
    let reply = client
        .get(format!("{}/v1/domains", server.base))
        .header("x-request-id", ID)
        .send()
        .await
        .unwrap();
    assert_eq!(reply.status(), 200);

    // Batches go every 5 s (OTEL_BSP_SCHEDULE_DELAY's default).
    let deadline = Instant::now() + Duration::from_secs(30);
    let span = loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let export = tokio::time::timeout(left, received.recv())
            .await
            .expect("no span of the request reached the collector in 30 s")
            .unwrap();
        let service = export.resource_spans.iter().find_map(|r| {
            let resource = r.resource.as_ref()?;
            match attribute(&resource.attributes, "service.name") {
                Some(Any::StringValue(name)) => Some(name.clone()),
                _ => None,
            }
        });
        assert_eq!(service.as_deref(), Some("travd"));
        let found = export
            .resource_spans
            .iter()
            .flat_map(|r| &r.scope_spans)
            .flat_map(|s| &s.spans)
            .find(|s| {
                s.name == "request"
                    && matches!(attribute(&s.attributes, "request_id"), Some(Any::StringValue(id)) if id == ID)
            })
            .cloned();
        if let Some(span) = found {
            break span;
        }
    };
    assert!(
        matches!(attribute(&span.attributes, "route"), Some(Any::StringValue(r)) if r == "/v1/domains"),
        "{:?}",
        span.attributes
    );
    assert!(
        matches!(attribute(&span.attributes, "status"), Some(Any::StringValue(s)) if s == "200"),
        "{:?}",
        span.attributes
    );
    assert!(span.end_time_unix_nano >= span.start_time_unix_nano);
    server.terminate(Duration::from_secs(10));
}
