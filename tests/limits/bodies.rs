//! Bodies: limits hold while decoding, so a body of tiny rows costs memory
//! bounded by the limits, not by its row count.

use crate::{mission_on, started};

/// A body of `size` bytes: `head`, then `row` repeated, then `tail`.
fn body_of(size: usize, head: &str, row: &str, tail: &str) -> String {
    let rows = (size - head.len() - tail.len()) / row.len();
    let mut body = String::with_capacity(size);
    body.push_str(head);
    for _ in 0..rows {
        body.push_str(row);
    }
    // The last row's separator must not dangle before the tail.
    if tail.starts_with(']') {
        body.pop();
    }
    body.push_str(tail);
    body
}

#[tokio::test]
async fn sixteen_mb_bodies_of_tiny_rows_raise_peak_memory_by_under_64_mb() {
    let (server, client) = started("tiny-rows", &[]).await;
    let mission = mission_on(&server, &client, "gravel").await;
    let size = 16_000_000;
    let bodies = [
        (
            "samples",
            "text/csv",
            body_of(size, "pitch_deg,slip\n", "5,0.1\n", ""),
        ),
        (
            "samples",
            "application/json",
            body_of(
                size,
                r#"{"samples": ["#,
                r#"{"pitch_deg":5,"slip":0.1},"#,
                "]}",
            ),
        ),
        (
            "predict",
            "application/json",
            body_of(size, r#"{"index": "slip", "x": ["#, "[5],", "]}"),
        ),
    ];
    let (_, peak_before) = server.memory_kb();
    for (path, media, body) in bodies {
        let r = client
            .post(format!("{}/v1/missions/{mission}/{path}", server.base))
            .header("content-type", media)
            .body(body)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        let problem: serde_json::Value = r.json().await.unwrap();
        assert_eq!(status, 413, "{path} {media}: {problem}");
        assert!(
            problem["detail"].as_str().unwrap().contains("split"),
            "{problem}"
        );
    }
    let (_, peak_after) = server.memory_kb();
    let grown_mb = (peak_after.saturating_sub(peak_before)) as f64 / 1024.0;
    eprintln!(
        "three 16 MB bodies of tiny rows: peak resident memory {} -> {} MB (+{grown_mb:.1})",
        peak_before / 1024,
        peak_after / 1024
    );
    assert!(grown_mb < 64.0, "peak memory grew by {grown_mb:.1} MB");
    let stored: serde_json::Value = client
        .get(format!("{}/v1/missions/{mission}/samples", server.base))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(stored["total"], 0, "nothing stored: {stored}");
}
