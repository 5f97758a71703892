//! Fuzz target: `rigcal::fuzzing::ros1` on arbitrary bytes (must never panic).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    rigcal::fuzzing::ros1(data);
});
