//! Fuzz target: `rigcal::fuzzing::g2o` on arbitrary bytes (must never panic).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    rigcal::fuzzing::g2o(data);
});
