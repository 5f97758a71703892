//! The fuzz seed corpora (`fuzz/seeds/<target>/`) run through the same entry points as the
//! `cargo fuzz` targets: no input may panic. Inputs that once crashed a reader are added there,
//! so they stay regression tests on the stable toolchain.

use std::path::Path;

fn run_corpus(target: &str, entry: fn(&[u8])) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds").join(target);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{}: no seeds", dir.display());
    let mut panicked = Vec::new();
    for file in &files {
        let data = std::fs::read(file).unwrap();
        // Every seed and every truncation of it at a few lengths.
        let mut cuts = vec![data.len()];
        for k in 1..8 {
            cuts.push(data.len() * k / 8);
        }
        for cut in cuts {
            let slice = &data[..cut];
            if std::panic::catch_unwind(|| entry(slice)).is_err() {
                panicked.push(format!("{} (first {cut} bytes)", file.display()));
            }
        }
    }
    assert!(panicked.is_empty(), "{target}: panics on {panicked:#?}");
}

#[test]
fn tum_seeds() {
    run_corpus("tum", rigcal::fuzzing::tum);
}

#[test]
fn g2o_seeds() {
    run_corpus("g2o", rigcal::fuzzing::g2o);
}

#[test]
fn pcd_seeds() {
    run_corpus("pcd", rigcal::fuzzing::pcd);
}

#[test]
fn config_seeds() {
    run_corpus("config", rigcal::fuzzing::config);
}

#[test]
fn mcap_seeds() {
    run_corpus("mcap", rigcal::fuzzing::mcap);
}

#[test]
fn cdr_seeds() {
    run_corpus("cdr", rigcal::fuzzing::cdr);
}

#[test]
fn ros1_seeds() {
    run_corpus("ros1", rigcal::fuzzing::ros1);
}
