//! The check that a page of a mission's samples describes one state of
//! the mission, shared by the tests that read pages while batches land.

use serde_json::Value;

/// The query of the page that appends extend: just before the end as last
/// seen (`last_total`), `limit` long; and the position it starts after.
pub fn last_page_query(last_total: u64, limit: u64) -> (String, Option<u64>) {
    let after = last_total.checked_sub(3);
    let query = after.map_or(format!("?limit={limit}"), |a| {
        format!("?after={a}&limit={limit}")
    });
    (query, after)
}

/// Asserts that `page`, asked for with `after` and `limit` when the total
/// was last seen as `last_total`, is whole: its samples run up to its
/// total, and it has a `next` exactly when samples lie beyond it. Its
/// total.
pub fn assert_whole_page(page: &Value, after: Option<u64>, limit: u64, last_total: u64) -> u64 {
    let total = page["total"].as_u64().expect("a total");
    let from = after.map_or(0, |a| a + 1);
    let got = page["samples"].as_array().expect("samples").len() as u64;
    assert!(total >= last_total, "{page}");
    assert_eq!(got, (total - from).min(limit), "after {after:?}: {page}");
    let beyond = from + got < total;
    assert_eq!(
        page["next"].as_u64(),
        beyond.then(|| from + got - 1),
        "{page}"
    );
    total
}
