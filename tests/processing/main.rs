//! Raw logs to samples on synthetic traverses with known truth: geometry,
//! slip (positive and negative) and power as built, every skip reason, and
//! the streaming processor equal to the batch one.

use travd::processing::synthetic::Traverse;
use travd::processing::{Processor, Record, SkipReason, VehicleProfile, parse_log, process};

const PROFILE: &str = include_str!("../../data/example/rover.toml");

fn profile() -> VehicleProfile {
    VehicleProfile::from_toml(PROFILE).unwrap()
}

fn traverse(pitch: f64, roll: f64, yaw: f64, wheel: f64, actual: f64) -> Traverse {
    Traverse {
        pitch_deg: pitch,
        roll_deg: roll,
        yaw_deg: yaw,
        wheel_speed: wheel,
        actual_speed: actual,
        duration_s: 12.0,
        point_noise_m: 0.01,
        points_per_cloud: 3000,
        motors: vec![(24.0, 1.5), (23.5, 2.25)],
        seed: 7,
        origin: [0.0; 3],
    }
}

/// Every window's outcome, streamed record by record.
fn outcomes(records: Vec<Record>) -> Vec<travd::processing::WindowOutcome> {
    let mut p = Processor::new(profile(), "test_plane", 1.0).unwrap();
    let mut out = Vec::new();
    for r in records {
        out.extend(p.push(r).unwrap());
    }
    out.extend(p.finish());
    out
}

#[test]
fn a_plane_gives_back_its_pitch_roll_roughness_slip_and_power() {
    let profile = profile();
    // Positive slip climbing, and negative slip (pushed faster than the
    // wheels turn) on a gentler diagonal.
    for t in [
        traverse(12.0, 4.0, 30.0, 0.20, 0.15),
        traverse(8.0, -3.0, -60.0, 0.15, 0.18),
        traverse(21.0, 0.0, 135.0, 0.20, 0.07),
    ] {
        let (samples, report) =
            process(t.records(&profile, 100.0), &profile, "test_plane", 1.0).unwrap();
        assert_eq!(report.windows, 12, "{report:?}");
        assert_eq!(samples.len(), 12, "{report:?}");
        let (slip, power) = (t.true_slip(), t.true_power(&profile));
        let tilt = (t.pitch_deg.to_radians().tan().powi(2) + t.roll_deg.to_radians().tan().powi(2))
            .sqrt()
            .atan();
        let expected_rough = t.point_noise_m * tilt.cos();
        let mean_rough =
            samples.iter().map(|s| s.roughness_m.unwrap()).sum::<f64>() / samples.len() as f64;
        assert!(
            (mean_rough - expected_rough).abs() < 0.05 * expected_rough,
            "mean roughness {mean_rough} vs {expected_rough}"
        );
        for s in &samples {
            assert!(
                (s.pitch_deg - t.pitch_deg).abs() < 0.5,
                "pitch {} vs {}",
                s.pitch_deg,
                t.pitch_deg
            );
            let roll = s.roll_deg.unwrap();
            assert!(
                (roll - t.roll_deg).abs() < 0.5,
                "roll {roll} vs {}",
                t.roll_deg
            );
            // Noise is vertical; roughness is the orthogonal RMS residual.
            let rough = s.roughness_m.unwrap();
            assert!(
                (rough - expected_rough).abs() < 0.3 * expected_rough,
                "roughness {rough} vs {expected_rough}"
            );
            let got = s.slip.unwrap();
            assert!((got - slip).abs() < 0.01, "slip {got} vs {slip}");
            // 24*1.5*2 + 23.5*2.25*2: the right motors mirrored to the left.
            assert!(
                (s.power_w.unwrap() - power).abs() < 1e-9 * power,
                "{:?} vs {power}",
                s.power_w
            );
            assert_eq!(s.rover.as_deref(), Some("example-rover"));
            assert_eq!(s.domain, "test_plane");
        }
        assert!((power - (24.0 * 1.5 + 23.5 * 2.25) * 2.0).abs() < 1e-12);
    }
    assert!(traverse(8.0, 0.0, 0.0, 0.15, 0.18).true_slip() < 0.0);
}

#[test]
fn streaming_record_by_record_equals_the_batch() {
    let profile = profile();
    let records = traverse(10.0, 2.0, 10.0, 0.2, 0.16).records(&profile, 0.0);
    let (batch, _) = process(records.clone(), &profile, "test_plane", 1.0).unwrap();
    let streamed: Vec<_> = outcomes(records)
        .into_iter()
        .filter_map(|o| o.result.ok())
        .collect();
    assert_eq!(streamed, batch);
}

#[test]
fn every_skip_reason_is_counted_and_nothing_is_made_up() {
    let profile = profile();
    let kinds = |records: Vec<Record>| -> Vec<String> {
        outcomes(records)
            .into_iter()
            .map(|o| match o.result {
                Ok(_) => "sample".to_string(),
                Err(r) => r.kind().to_string(),
            })
            .collect()
    };
    // Stationary: the wheels do not turn.
    let still = traverse(10.0, 0.0, 0.0, 0.0, 0.0).records(&profile, 0.0);
    assert!(kinds(still).iter().all(|k| k == "stationary"));

    // A gap: no pose between 3.2 s and 4.1 s spoils the windows it touches.
    let mut gap = traverse(10.0, 0.0, 0.0, 0.2, 0.15).records(&profile, 0.0);
    gap.retain(|r| !(matches!(r, Record::Pose { .. }) && (3.2..4.1).contains(&r.time())));
    let k = kinds(gap.clone());
    assert_eq!(k[3], "gap");
    assert_eq!(k[4], "gap");
    assert_eq!(k[2], "sample");
    assert_eq!(k[6], "sample");
    let (samples, report) = process(gap, &profile, "x", 1.0).unwrap();
    assert_eq!(report.skipped.get("gap"), Some(&2));
    assert_eq!(samples.len() + 2, report.windows);

    // Too few points: sparse clouds.
    let mut sparse = traverse(10.0, 0.0, 0.0, 0.2, 0.15);
    sparse.points_per_cloud = 20;
    assert!(
        kinds(sparse.records(&profile, 0.0))
            .iter()
            .all(|k| k == "too_few_points")
    );

    // Degenerate: every point on one line under the right wheels.
    let mut line = traverse(0.0, 0.0, 0.0, 0.2, 0.15).records(&profile, 0.0);
    for r in &mut line {
        if let Record::Cloud { points, .. } = r {
            *points = (0..400).map(|i| [i as f64 * 0.01, -0.225, 0.0]).collect();
        }
    }
    assert!(kinds(line).iter().all(|k| k == "degenerate_points"));

    // Non-finite: a vehicle pointing straight up has no heading.
    let mut upright = traverse(10.0, 0.0, 0.0, 0.2, 0.15).records(&profile, 0.0);
    let up = std::f64::consts::FRAC_PI_4;
    for r in &mut upright {
        if let Record::Pose { orientation, .. } = r {
            // Rotation of -90 degrees about y: the x axis points up.
            *orientation = [up.cos(), 0.0, -up.sin(), 0.0];
        }
    }
    let reasons: Vec<_> = outcomes(upright)
        .into_iter()
        .map(|o| o.result.unwrap_err())
        .collect();
    assert!(
        reasons
            .iter()
            .all(|r| *r == SkipReason::NonFinite { what: "heading" }),
        "{reasons:?}"
    );
}

#[test]
fn bad_logs_and_profiles_are_refused_by_line_and_key() {
    let e = parse_log("{\"channel\":\"encoder\",\"t\":0,\"wheel\":\"a\",\"counts\":1}\n{\"channel\":\"pose\",\"t\":1}\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 2"), "{e}");
    let e =
        parse_log("{\"channel\":\"pose\",\"t\":1,\"position\":[0,0,0],\"orientation\":[2,0,0,0]}")
            .unwrap_err()
            .to_string();
    assert!(e.contains("norm"), "{e}");
    let e = parse_log("{\"channel\":\"radar\",\"t\":1}")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 1") && e.contains("radar"), "{e}");
    // A time so large that windows could not advance (f64 spacing beyond
    // a window) is refused, and so is a window that short.
    let e = parse_log("{\"channel\":\"encoder\",\"t\":1e300,\"wheel\":\"a\",\"counts\":1}")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 1") && e.contains("beyond"), "{e}");
    assert!(
        parse_log("{\"channel\":\"encoder\",\"t\":1.7e9,\"wheel\":\"a\",\"counts\":1}").is_ok()
    );
    let e = Processor::new(profile(), "x", 1e-6)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("at least"), "{e}");
    let e = VehicleProfile::from_toml(&format!("{PROFILE}\nwheel_diameter = 0.2\n"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("wheel_diameter"), "{e}");
    let e = VehicleProfile::from_toml(
        &PROFILE.replace("rear_left = \"rear_right\"", "rear_left = \"rear_centre\""),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("rear_centre"), "{e}");
}

#[test]
fn the_example_log_is_the_generator_output_and_processes() {
    let profile = profile();
    let expected: String = example_traverse()
        .records(&profile, 0.0)
        .iter()
        .map(|r| serde_json::to_string(r).unwrap() + "\n")
        .collect();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/example/traverse.jsonl");
    if std::env::var_os("TRAVD_WRITE_EXAMPLE").is_some() {
        std::fs::write(path, &expected).unwrap();
    }
    let committed = std::fs::read_to_string(path).unwrap();
    assert!(
        committed == expected,
        "data/example/traverse.jsonl is stale: rerun with TRAVD_WRITE_EXAMPLE=1"
    );
    let (samples, report) = process(
        parse_log(&committed).unwrap(),
        &profile,
        "example_slope",
        1.0,
    )
    .unwrap();
    assert_eq!(report.windows, 15);
    let skipped: usize = report.skipped.values().sum();
    assert_eq!(samples.len() + skipped, 15, "{report:?}");
    assert!(samples.len() >= 10, "{report:?}");
    assert!(
        report.skipped.keys().all(|k| k == "too_few_points"),
        "{report:?}"
    );
}

/// The committed example: 15 s up a 14 degree slope at 25% slip, sparse
/// clouds (so the first windows lack points and are skipped).
pub fn example_traverse() -> Traverse {
    Traverse {
        pitch_deg: 14.0,
        roll_deg: 2.0,
        yaw_deg: 20.0,
        wheel_speed: 0.2,
        actual_speed: 0.15,
        duration_s: 15.0,
        point_noise_m: 0.01,
        points_per_cloud: 600,
        motors: vec![(24.0, 1.6), (24.0, 2.1)],
        seed: 2026,
        origin: [0.0; 3],
    }
}

#[test]
fn a_clock_jump_is_counted_as_gap_windows_without_building_them() {
    // Two climbs ten million seconds apart (a clock reset, or a corrupt
    // timestamp): the fuzzer found that each empty second was once built
    // as its own window, gigabytes for one bad record.
    let profile = profile();
    let first = traverse(10.0, 0.0, 0.0, 0.2, 0.15).records(&profile, 0.0);
    let second = traverse(14.0, 0.0, 0.0, 0.2, 0.12).records(&profile, 1e7);
    let (alone_1, report_1) = process(first.clone(), &profile, "x", 1.0).unwrap();
    let (alone_2, report_2) = process(second.clone(), &profile, "x", 1.0).unwrap();
    let mut both = first;
    both.extend(second);
    let (samples, report) = process(both, &profile, "x", 1.0).unwrap();
    // Each climb's samples as when processed alone, in order.
    let expected: Vec<_> = alone_1.into_iter().chain(alone_2).collect();
    assert_eq!(samples, expected);
    // Every window between them is one gap, and every window is counted.
    let gaps = report.skipped["gap"];
    let gaps_alone =
        report_1.skipped.get("gap").unwrap_or(&0) + report_2.skipped.get("gap").unwrap_or(&0);
    let span_1 = report_1.windows;
    assert_eq!(
        gaps - gaps_alone,
        10_000_000 - span_1,
        "the empty seconds between the climbs"
    );
    assert_eq!(
        report.windows,
        report.samples + report.skipped.values().sum::<usize>()
    );
    assert_eq!(report.windows, 10_000_000 + report_2.windows);
}
