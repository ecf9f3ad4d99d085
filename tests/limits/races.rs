//! Racing writes: domain delete, append and mission creation are atomic
//! with respect to each other.

use reqwest::Method;
use serde_json::{Value, json};

use crate::{send, started};

const ROUNDS: usize = 1000;

/// The samples of round `round`'s batch carry its rover label.
fn batch(round: usize) -> Value {
    let rover = format!("round-{round}");
    json!({"samples": [
        {"pitch_deg": 4.0, "slip": 0.1, "rover": rover},
        {"pitch_deg": 6.0, "slip": 0.2, "rover": rover},
    ]})
}

#[tokio::test]
async fn a_thousand_rounds_of_delete_append_and_create_leave_no_lost_append_and_no_orphan() {
    let (server, client) = started("races", &[]).await;
    let base = server.base.clone();
    let mut outcomes = [0usize; 3];
    for round in 0..ROUNDS {
        let domain = format!("{base}/v1/domains/d{round}");
        let (status, _) = send(&client, Method::PUT, domain.clone(), Some(&json!({}))).await;
        assert!(status < 300, "{status}");
        let (status, _) = send(
            &client,
            Method::POST,
            format!("{domain}/samples"),
            Some(&json!({"samples": [{"pitch_deg": 2.0, "slip": 0.05, "power_w": 20.0}]})),
        )
        .await;
        assert_eq!(status, 200);
        let body = batch(round);
        let mission = json!({"name": format!("m{round}"), "sources": [format!("d{round}")]});
        let ((deleted, _), (appended, _), (created, _)) = tokio::join!(
            send(&client, Method::DELETE, domain.clone(), None),
            send(
                &client,
                Method::POST,
                format!("{domain}/samples"),
                Some(&body)
            ),
            send(
                &client,
                Method::POST,
                format!("{base}/v1/missions"),
                Some(&mission)
            ),
        );
        assert!(matches!(deleted, 204 | 409), "delete: {deleted}");
        // An append is taken whole, or refused because the delete came first.
        assert!(matches!(appended, 200 | 404), "append: {appended}");
        // A mission on a domain deleted first: its source is missing, 404.
        assert!(matches!(created, 201 | 404), "create: {created}");
        outcomes[0] += usize::from(deleted == 204);
        outcomes[2] += usize::from(created == 201);
        let (exists, listed) = send(&client, Method::GET, format!("{domain}/samples"), None).await;
        if exists == 200 {
            // The domain is there: the append that was acknowledged is
            // there too, whole (it came after the delete or there was none).
            let rover = format!("round-{round}");
            let ours = listed["samples"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|s| s["rover"] == rover)
                .count();
            assert_eq!(ours, 2, "round {round}: {listed}");
            assert_eq!(
                appended, 200,
                "round {round}: refused by a domain that stays"
            );
            assert_eq!(deleted, 409, "round {round}: deleted yet still listed");
            outcomes[1] += 1;
        } else {
            assert_eq!(exists, 404);
            assert_eq!(deleted, 204, "round {round}: gone without a delete");
            assert_ne!(created, 201, "round {round}: a mission on a deleted domain");
        }
    }
    let (_, missions) = send(&client, Method::GET, format!("{base}/v1/missions"), None).await;
    let (_, domains) = send(&client, Method::GET, format!("{base}/v1/domains"), None).await;
    let names: Vec<&str> = domains
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["name"].as_str().unwrap())
        .collect();
    for mission in missions.as_array().unwrap() {
        for source in mission["sources"].as_array().unwrap() {
            assert!(names.contains(&source.as_str().unwrap()), "{mission}");
        }
    }
    eprintln!(
        "{ROUNDS} rounds: {} deletes took effect, {} domains kept their append, {} missions created, none orphaned",
        outcomes[0], outcomes[1], outcomes[2]
    );
    // The race is real only if each side won sometimes.
    assert!(outcomes[0] > 0 && outcomes[2] > 0, "{outcomes:?}");
}
