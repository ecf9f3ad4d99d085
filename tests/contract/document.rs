//! The OpenAPI document is derived from code; these check that what it
//! states is what the parsers do and what the constants say, so a change to
//! one without the other fails here before Schemathesis runs.

use regex::Regex;
use serde_json::Value;

use travd::domain::names::{KEY_PATTERN, TITLE_PATTERN};
use travd::domain::time::TIME_PATTERN;
use travd::domain::{DomainName, MAX_BATCH, MissionName, SampleTime};
use travd::service::{MAX_QUERY_POINTS, MAX_SAMPLE_PAGE};

fn document() -> Value {
    serde_json::to_value(travd::api::rest::openapi_document()).expect("the document serialises")
}

#[test]
fn names_match_their_pattern_exactly_when_the_parser_takes_them() {
    let key = Regex::new(KEY_PATTERN).unwrap();
    let title = Regex::new(TITLE_PATTERN).unwrap();
    let long = "a".repeat(64);
    let too_long = "a".repeat(65);
    for s in [
        "gravel",
        "a",
        "0",
        "loose_sand-2.b",
        "m12",
        &long,
        &too_long,
        "",
        ".",
        "..",
        "-rf",
        "_x",
        ".hidden",
        "a b",
        "a/b",
        "x\u{0}",
        "é",
        "a\n",
    ] {
        assert_eq!(
            key.is_match(s),
            DomainName::parse("name", s).is_ok(),
            "{s:?}: the pattern and the parser disagree"
        );
    }
    let long_title = "x".repeat(200);
    let too_long_title = "x".repeat(201);
    for s in [
        "dune 1",
        "  dune ",
        "   ",
        "",
        "a\nb",
        "a\u{7f}",
        "a\u{85}b",
        "\u{a0}",
        "\u{3000}x",
        "ünïcode 東",
        &long_title,
        &too_long_title,
    ] {
        let bounded = s.chars().count() <= 200;
        assert_eq!(
            title.is_match(s) && bounded,
            MissionName::parse("name", s).is_ok(),
            "{s:?}: the pattern and the parser disagree"
        );
    }
}

#[test]
fn times_match_their_pattern_exactly_when_the_parser_takes_them() {
    let pattern = Regex::new(TIME_PATTERN).unwrap();
    let mut cases: Vec<String> = [
        "0",
        "1797400642",
        "1797400642.",
        "1797400642.5",
        "12345678901",
        "123456789012",
        "1.1234567890",
        ".5",
        "1.2.3",
        "",
        " 0",
        "2026-12-16T05:57:22Z",
        "2026-12-16t05:57:22z",
        "2026-12-16 05:57:22+02:00",
        "2026-12-16T05:57:22.123456789Z",
        "2026-12-16T05:57:22.1234567890Z",
        "2026-12-16T05:57:22.Z",
        "2026-12-16T05:57:22",
        "2026-12-16T24:00:00Z",
        "2026-12-16T23:60:00Z",
        "2026-12-16T23:59:60Z",
        "1969-12-31T23:59:59Z",
        "1970-01-01T00:00:00+01:00",
        "9999-12-31T23:59:59-99:99",
        "2026-12-16T05:57:22+0200",
        "2026-12-16T05:57:22 ",
        "x2026-12-16T05:57:22Z",
    ]
    .map(String::from)
    .to_vec();
    // Every month's last day and the day after, in leap and common years
    // (century rules included).
    for year in [1970, 1972, 2000, 2023, 2024, 2100, 2400, 9996, 9999] {
        for month in 1..=12 {
            for day in [28, 29, 30, 31, 32] {
                cases.push(format!("{year:04}-{month:02}-{day:02}T12:00:00Z"));
            }
        }
    }
    for s in &cases {
        assert_eq!(
            pattern.is_match(s),
            SampleTime::parse("time", s).is_ok(),
            "{s:?}: the pattern and the parser disagree"
        );
    }
}

#[test]
fn the_document_states_the_limits_declared_in_code() {
    let doc = document();
    let schemas = &doc["components"]["schemas"];
    let batch = &schemas["MissionBatch"]["properties"]["samples"];
    assert_eq!(batch["maxItems"], MAX_BATCH);
    assert_eq!(batch["minItems"], 1);
    let points = &schemas["QueryPointsSchema"];
    assert_eq!(points["maxItems"], MAX_QUERY_POINTS);
    let page = doc["paths"]["/v1/missions/{id}/samples"]["get"]["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "limit")
        .cloned()
        .unwrap();
    assert_eq!(page["schema"]["maximum"], MAX_SAMPLE_PAGE);
    assert_eq!(schemas["DomainName"]["pattern"], KEY_PATTERN);
    for batch in ["MissionBatch", "DomainBatch"] {
        let sample = &schemas[batch]["properties"]["samples"]["items"]["allOf"][0]["properties"];
        for (name, range) in travd::samples::FIELD_RANGES {
            assert_eq!(sample[name]["minimum"], *range.start(), "{batch} {name}");
            assert_eq!(sample[name]["maximum"], *range.end(), "{batch} {name}");
        }
    }
    assert_eq!(
        schemas["MissionRequest"]["properties"]["seed"]["maximum"],
        travd::domain::mission::MAX_SEED
    );
    use travd::domain::route::{MAX_COMPARED_ROUTES, MAX_ROUTE_SAMPLES, MAX_ROUTE_SEGMENTS};
    let route = &schemas["RouteRequest"]["properties"];
    assert_eq!(route["segments"]["maxItems"], MAX_ROUTE_SEGMENTS);
    assert_eq!(route["samples"]["maximum"], MAX_ROUTE_SAMPLES);
    assert_eq!(
        schemas["CompareRequest"]["properties"]["routes"]["maxItems"],
        MAX_COMPARED_ROUTES
    );
}

#[test]
fn every_operation_names_its_scope_problems_and_request_id() {
    let doc = document();
    let mut operations = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            operations += 1;
            let at = format!("{method} {path}");
            let scopes = &op["security"][0]["bearer"];
            assert!(
                scopes.as_array().is_some_and(|s| !s.is_empty()),
                "{at}: no scope"
            );
            let responses = op["responses"].as_object().unwrap();
            for status in ["400", "401", "403", "404", "503"] {
                let problem = &responses[status]["content"]["application/problem+json"];
                assert!(problem.is_object(), "{at}: {status} is not problem+json");
            }
            for (status, response) in responses {
                assert!(
                    response["headers"]["x-request-id"].is_object(),
                    "{at}: {status} lacks x-request-id"
                );
            }
            assert!(op["operationId"].is_string(), "{at}: no operationId");
        }
    }
    // 22 paths, 30 operations: the REST API of docs/api.md.
    assert_eq!(doc["paths"].as_object().unwrap().len(), 22);
    assert_eq!(operations, 30);
}

#[test]
fn the_readme_lists_the_ranges_intake_checks() {
    let readme = include_str!("../../README.md");
    for (name, range) in travd::samples::FIELD_RANGES {
        let row = readme
            .lines()
            .find(|l| l.starts_with(&format!("| `{name}` |")))
            .unwrap_or_else(|| panic!("README has no range row for {name}"));
        assert!(
            row.ends_with(&format!("| {} | {} |", range.start(), range.end())),
            "README's {name} row {row:?} is not {range:?}"
        );
    }
}

/// What a user reads describes the product: no development notes (why a
/// type is boxed, what the code does "so far", which issue asked for it).
#[test]
fn the_document_carries_no_development_talk() {
    let text = serde_json::to_string(&document()).expect("serialises");
    for phrase in DEVELOPMENT_TALK {
        assert!(
            !text.to_lowercase().contains(&phrase.to_lowercase()),
            "/openapi.json says {phrase:?}"
        );
    }
}

/// Phrases of development notes, which belong in `//` comments.
pub const DEVELOPMENT_TALK: [&str; 4] = ["Boxed", "so far", "issue ", "TODO"];
