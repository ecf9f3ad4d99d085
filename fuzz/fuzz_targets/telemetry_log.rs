//! Raw telemetry logs: the JSON-lines decoder and the windowing that turns
//! records into samples answer any input without panicking, and every
//! sample the windowing produces is valid.
#![no_main]

use libfuzzer_sys::fuzz_target;
use travd::processing::{VehicleProfile, parse_log, process};

const PROFILE: &str = include_str!("../../data/example/rover.toml");

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(records) = parse_log(text) else {
        return;
    };
    let profile = VehicleProfile::from_toml(PROFILE).expect("the example profile is valid");
    if let Ok((samples, _report)) = process(records, &profile, "fuzzed", 1.0) {
        for s in &samples {
            assert!(
                s.validate().is_ok(),
                "windowing produced an invalid sample: {s:?}"
            );
        }
    }
});
