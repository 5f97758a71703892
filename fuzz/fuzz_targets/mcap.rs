//! Fuzz target: `rigcal::fuzzing::mcap` on arbitrary bytes (must never panic).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    rigcal::fuzzing::mcap(data);
});
