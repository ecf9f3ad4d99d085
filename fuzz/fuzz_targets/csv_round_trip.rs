//! CSV samples: whatever the parser accepts, writing it back and parsing
//! again gives the same samples (the export a mission's data rebuilds from
//! must not drift).
#![no_main]

use libfuzzer_sys::fuzz_target;
use travd::samples::csv::{parse_samples, write_samples};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(samples) = parse_samples(text) else {
        return;
    };
    let written = write_samples(&samples);
    let again =
        parse_samples(&written).unwrap_or_else(|e| panic!("written CSV refused: {e}\n{written}"));
    assert_eq!(samples, again, "round trip changed the samples:\n{written}");
});
