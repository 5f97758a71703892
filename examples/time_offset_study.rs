//! Controlled experiment on the time offset `δ` of the hand-eye pipeline: the synthetic handheld
//! recording (`rigcal::evaluation::synthetic`) with each noise source switched on or off and
//! several true offsets (on and between camera stamps), over several seeds; prints the mean and
//! RMS δ error of the two-stage result, the mean reported σ and the largest |error| / σ.
//!
//! `cargo run --release --example time_offset_study [-- SEEDS [PAIRS_PER_INTERVAL [geodesic|cubic [matched]]]]`
//! (defaults: 8 seeds, the association's defaults, the pipeline's default noise settings;
//! `matched`: the refinement's per-pose noise set to the simulator's, to check that the reported
//! σ is honest rather than only conservative).

use nalgebra::{Matrix6, Vector6};
use rigcal::calibrate::association::AssociationSettings;
use rigcal::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineSettings, TimeOffsetMode};
use rigcal::evaluation::synthetic::Scenario;
use rigcal::evaluation::CalibrationError;
use rigcal_factors::pose_interpolation::Interpolation;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(8);
    let mut association = AssociationSettings::default();
    if let Some(p) = args.get(2).and_then(|s| s.parse().ok()) {
        association.pairs_per_interval = p;
    }
    match args.get(3).map(String::as_str) {
        Some("geodesic") => association.interpolation = Interpolation::Geodesic,
        Some("cubic") => association.interpolation = Interpolation::CubicHermite,
        Some(other) => panic!("unknown interpolation {other} (geodesic or cubic)"),
        None => {}
    }
    let matched = args.get(4).map(String::as_str) == Some("matched");
    eprintln!("{} seed(s), {association:?}, noise settings {}", seeds, if matched { "matched" } else { "default" });
    let base = Scenario::handheld(1);
    let noise_cases = [
        ("no noise", (0.0, 0.0), (0.0, 0.0)),
        ("LiDAR noise only", base.lidar_noise, (0.0, 0.0)),
        ("camera noise only", (0.0, 0.0), base.camera_noise),
        ("both", base.lidar_noise, base.camera_noise),
    ];
    println!("| noise | camera Hz | scale | true δ (ms) | mean δ error (ms) | RMS δ error (ms) | mean σ (ms) | max |err|/σ | mean rot. (°) | mean trans. (mm) | mean scale error (%) |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for (name, lidar_noise, camera_noise) in noise_cases {
        for (rate, scale, delta) in
            [(30.0, 1.0, 0.0), (30.0, 1.0, 1.0 / 60.0), (30.0, 2.3, 0.037), (30.0, 3.0, -0.1), (10.0, 1.0, 0.037)]
        {
            let mut errs = Vec::new();
            let mut sigmas = Vec::new();
            let (mut rot, mut trans, mut sc) = (0.0, 0.0, 0.0);
            for seed in 0..seeds {
                let s = Scenario {
                    seed: 100 + seed,
                    lidar_noise,
                    camera_noise,
                    camera_rate_hz: rate,
                    scale,
                    time_offset_s: delta,
                    ..base.clone()
                };
                let (lidar, camera) = s.generate();
                let mut settings = PipelineSettings {
                    camera_metric: scale == 1.0,
                    mode: Mode::TwoStage,
                    time_offset: TimeOffsetMode::Auto { center_s: 0.0, range_s: 0.15 },
                    association: association.clone(),
                    ..PipelineSettings::default()
                };
                if matched {
                    // Noise-free parts get a tiny σ (a covariance must be positive definite).
                    let cov = |(r, t): (f64, f64)| {
                        let (r, t) = (r.max(1e-6), t.max(1e-6));
                        Matrix6::from_diagonal(&Vector6::new(r * r, r * r, r * r, t * t, t * t, t * t))
                    };
                    settings.refine.lidar_noise.jitter = cov(lidar_noise);
                    settings.refine.camera_noise.jitter = cov(camera_noise);
                }
                match calibrate_trajectories(&lidar, &camera, &settings, &mut |_| {}) {
                    Ok(r) => {
                        errs.push(r.time_offset - delta);
                        sigmas.push(r.time_offset_std.unwrap_or(f64::NAN));
                        let e = CalibrationError::between(&s.extrinsic, &r.extrinsic);
                        rot += e.rotation_deg;
                        trans += e.translation_m;
                        sc += (r.scales[0] / scale - 1.0).abs();
                    }
                    Err(e) => eprintln!("{name}, seed {seed}: {e}"),
                }
            }
            let n = errs.len().max(1) as f64;
            let mean = errs.iter().sum::<f64>() / n;
            let rms = (errs.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
            let sigma = sigmas.iter().sum::<f64>() / n;
            let worst = errs.iter().zip(&sigmas).map(|(e, s)| e.abs() / s).fold(0.0, f64::max);
            println!(
                "| {name} | {rate} | {scale} | {:.1} | {:.3} | {:.3} | {:.3} | {:.1} | {:.4} | {:.2} | {:.3} |",
                1000.0 * delta,
                1000.0 * mean,
                1000.0 * rms,
                1000.0 * sigma,
                worst,
                rot / n,
                1000.0 * trans / n,
                100.0 * sc / n
            );
        }
    }
}
