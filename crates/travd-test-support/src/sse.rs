//! Reading a server-sent event stream in tests (the dashboard's
//! `/v1/missions/{id}/events`), shared by the API and replica tests.

use std::time::Duration;

use serde_json::Value;

/// Reads the stream until an event named `name` arrives; its data.
pub async fn next_event(stream: &mut reqwest::Response, buffer: &mut String, name: &str) -> Value {
    tokio::time::timeout(Duration::from_secs(120), async {
        loop {
            while let Some(end) = buffer.find("\n\n") {
                let block: String = buffer.drain(..end + 2).collect();
                let mut event = "message";
                let mut data = String::new();
                for line in block.lines() {
                    if let Some(v) = line.strip_prefix("event:") {
                        event = v.trim();
                    } else if let Some(v) = line.strip_prefix("data:") {
                        data.push_str(v.trim());
                    }
                }
                if event == name {
                    return serde_json::from_str(&data).unwrap();
                }
            }
            let chunk = stream
                .chunk()
                .await
                .unwrap()
                .expect("the stream stays open");
            buffer.push_str(std::str::from_utf8(&chunk).unwrap());
        }
    })
    .await
    .unwrap_or_else(|_| panic!("no {name} event within 120 s"))
}
