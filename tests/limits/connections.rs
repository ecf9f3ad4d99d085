//! Connections and requests: metric labels, half-sent headers, media types
//! and hosts.

use std::time::{Duration, Instant};

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::{grpc_channel, started};

/// A raw HTTP/1.1 exchange on a new connection; the status code.
async fn raw_status(addr: std::net::SocketAddr, request: &str) -> u16 {
    let mut socket = TcpStream::connect(addr).await.unwrap();
    socket.write_all(request.as_bytes()).await.unwrap();
    let mut reply = String::new();
    socket.read_to_string(&mut reply).await.unwrap();
    reply[9..12].parse().unwrap()
}

#[tokio::test]
async fn a_thousand_made_up_methods_and_paths_grow_metrics_by_under_5_kb() {
    let (server, client) = started("labels", &[]).await;
    let addr = server.http_addr();
    let metrics = || async {
        let url = format!("{}/metrics", server.ops);
        client.get(url).send().await.unwrap().text().await.unwrap()
    };
    // Warm: the series a refused request makes, once.
    raw_status(
        addr,
        &format!("WARM /warm HTTP/1.1\r\nHost: {addr}\r\nconnection: close\r\n\r\n"),
    )
    .await;
    let before = metrics().await.len();
    for i in 0..1000 {
        let request =
            format!("M{i}X /made/up/{i} HTTP/1.1\r\nHost: {addr}\r\nconnection: close\r\n\r\n");
        assert!(raw_status(addr, &request).await >= 400);
    }
    let mut grpc = tonic::client::Grpc::new(grpc_channel(&server).await);
    for i in 0..1000 {
        grpc.ready().await.unwrap();
        let path = if i % 2 == 0 {
            format!("/made.up.Service{i}/Call")
        } else {
            format!("/travd.v1.Missions/Bogus{i}")
        };
        let e = grpc
            .unary(
                tonic::Request::new(()),
                path.parse().unwrap(),
                tonic_prost::ProstCodec::<(), ()>::default(),
            )
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::Unimplemented, "{path}");
    }
    let after = metrics().await.len();
    let grown = after.saturating_sub(before);
    eprintln!("2,000 made-up methods and paths: /metrics {before} -> {after} bytes");
    assert!(grown < 5_000, "/metrics grew by {grown} bytes");
}

#[tokio::test]
async fn a_thousand_half_sent_headers_are_closed_in_time_and_others_are_served_meanwhile() {
    let timeout = Duration::from_secs(3);
    let (server, client) = started("half-headers", &["--header-timeout-s", "3"]).await;
    let addr = server.http_addr();
    let mut stalled = Vec::new();
    let opening = Instant::now();
    for _ in 0..1000 {
        let mut socket = TcpStream::connect(addr).await.unwrap();
        socket
            .write_all(b"GET /v1/domains HTTP/1.1\r\nHost: x\r\n")
            .await
            .unwrap();
        stalled.push((socket, Instant::now()));
    }
    eprintln!("opened 1,000 in {:?}", opening.elapsed());
    let mut slowest = Duration::ZERO;
    for _ in 0..5 {
        let started = Instant::now();
        let r = client
            .get(format!("{}/v1/domains", server.base))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
        slowest = slowest.max(started.elapsed());
    }
    eprintln!("with 1,000 stalled connections a normal request took at most {slowest:?}");
    assert!(slowest < Duration::from_millis(100), "{slowest:?}");
    // Each connection timed on its own, from its own last byte.
    let waits: Vec<_> = stalled
        .into_iter()
        .map(|(mut socket, opened)| {
            tokio::spawn(async move {
                let mut sink = Vec::new();
                let closed = tokio::time::timeout(timeout * 3, socket.read_to_end(&mut sink)).await;
                closed.is_ok().then(|| opened.elapsed())
            })
        })
        .collect();
    let mut latest = Duration::ZERO;
    for wait in waits {
        let closed_after = wait
            .await
            .unwrap()
            .expect("a stalled connection stays open");
        latest = latest.max(closed_after);
    }
    eprintln!("1,000 half-sent headers all closed within {latest:?} (timeout {timeout:?})");
    assert!(latest < timeout + Duration::from_secs(2), "{latest:?}");
}

#[tokio::test]
async fn a_connection_that_sends_nothing_is_closed_too_on_both_listeners() {
    let (server, _client) = started("silent", &["--header-timeout-s", "1"]).await;
    let grpc: std::net::SocketAddr = server.grpc.trim_start_matches("http://").parse().unwrap();
    for addr in [server.http_addr(), grpc] {
        let mut socket = TcpStream::connect(addr).await.unwrap();
        let started = Instant::now();
        let mut sink = Vec::new();
        let closed =
            tokio::time::timeout(Duration::from_secs(5), socket.read_to_end(&mut sink)).await;
        assert!(closed.is_ok(), "{addr}: a silent connection stays open");
        assert!(
            started.elapsed() >= Duration::from_millis(900),
            "{addr}: closed too early"
        );
    }
}

#[tokio::test]
async fn without_tokens_text_plain_is_415_and_a_foreign_host_421_or_403() {
    let (server, client) = started("admission", &[]).await;
    let r = client
        .post(format!("{}/v1/missions", server.base))
        .header("content-type", "text/plain")
        .body(r#"{"name": "x"}"#)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 415);
    let addr = server.http_addr();
    let rebinding =
        "GET /v1/domains HTTP/1.1\r\nHost: rebind.example:8080\r\nconnection: close\r\n\r\n";
    assert_eq!(raw_status(addr, rebinding).await, 421);
    let foreign_origin = format!(
        "GET /v1/domains HTTP/1.1\r\nHost: {addr}\r\nOrigin: https://evil.example\r\nconnection: close\r\n\r\n"
    );
    assert_eq!(raw_status(addr, &foreign_origin).await, 403);
    let listed: serde_json::Value = client
        .get(format!("{}/v1/missions", server.base))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(listed, serde_json::json!([]), "nothing was created");
}
