//! The hand-eye evaluation suite: every synthetic and real-trajectory case through
//! `calibrate_trajectories` in both modes; prints the error table (Markdown) for BENCHMARKS.md.
//!
//! `cargo run --release --example evaluate_handeye [-- --quick]`

use nalgebra::Vector3;
use rigcal::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineSettings, TimeOffsetMode};
use rigcal::evaluation::real::ground_truth_case;
use rigcal::evaluation::synthetic::{Scenario, VoFailure};
use rigcal::evaluation::CalibrationError;
use rigcal_engine::{SE3, SO3};
use rigcal_io::Trajectory;
use std::path::PathBuf;
use std::time::Instant;

struct Case {
    name: String,
    lidar: Trajectory,
    camera: Trajectory,
    truth: SE3,
    scale: Option<f64>,
    offset: f64,
    metric: bool,
    expect_weak: bool,
    time_offset_known: bool,
}

fn synthetic(name: &str, s: Scenario, metric: bool, expect_weak: bool) -> Case {
    let (lidar, camera) = s.generate();
    Case {
        name: name.into(),
        lidar,
        camera,
        truth: s.extrinsic,
        scale: (!metric).then_some(s.scale),
        offset: s.time_offset_s,
        metric,
        expect_weak,
        time_offset_known: false,
    }
}

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/trajectories/evo").join(rel)
}

fn main() {
    let mut cases = Vec::new();
    let base = Scenario::handheld(1);
    cases.push(synthetic("handheld, metric", base.clone(), true, false));
    cases.push(synthetic(
        "handheld, mono s=0.3, δ=+0.1 s",
        Scenario { scale: 0.3, time_offset_s: 0.1, ..base.clone() },
        false,
        false,
    ));
    cases.push(synthetic(
        "handheld, mono s=3, δ=−0.1 s",
        Scenario { scale: 3.0, time_offset_s: -0.1, ..base.clone() },
        false,
        false,
    ));
    cases.push(synthetic(
        "handheld, mono s=2.3, 2 % scale drift",
        Scenario { scale: 2.3, scale_drift: 0.02, time_offset_s: 0.037, ..base.clone() },
        false,
        false,
    ));
    cases.push(synthetic(
        "handheld, VO outliers (frozen 3 s, gap 2 s, relocalization)",
        Scenario {
            scale: 1.7,
            time_offset_s: 0.02,
            failures: vec![
                VoFailure::Frozen { start: 20.0, end: 23.0 },
                VoFailure::Gap { start: 40.0, end: 42.0 },
                VoFailure::Relocalization { at: 60.0, scale: 1.1 },
            ],
            ..base.clone()
        },
        false,
        false,
    ));
    cases.push(synthetic("ground robot (planar), metric", Scenario { planar: true, ..base.clone() }, true, true));
    cases.push(synthetic(
        "low excitation (10 %), mono",
        Scenario { excitation: 0.1, scale: 1.5, ..base.clone() },
        false,
        true,
    ));
    let x = SE3::new(SO3::exp(&Vector3::new(-1.2, 0.1, -1.5)), Vector3::new(0.08, -0.12, 0.05));
    for (name, gt, est, metric) in [
        ("TUM fr2_desk ORB-SLAM2 RGB-D", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", true),
        ("TUM fr2_desk ORB-SLAM2 mono keyframes", "fr2_desk_groundtruth.txt", "fr2_desk_ORB_kf_mono.txt", false),
        (
            "TUM fr1_xyz ORB-SLAM2 mono keyframes",
            "freiburg1_xyz-groundtruth.txt",
            "freiburg1_xyz-ORB_kf_mono.txt",
            false,
        ),
        ("TUM fr1_xyz RGBDSLAM", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", true),
        ("KITTI 00 ORB-SLAM2 stereo", "KITTI_00_gt.txt", "KITTI_00_ORB.txt", true),
        ("KITTI 00 S-PTAM stereo", "KITTI_00_gt.txt", "KITTI_00_SPTAM.txt", true),
    ] {
        match ground_truth_case(&data(gt), &data(est), &x, 10.0, Some(0.1037)) {
            Ok((lidar, camera)) => cases.push(Case {
                name: name.into(),
                lidar,
                camera,
                truth: x,
                scale: None,
                offset: 0.0,
                metric,
                // KITTI drives on a plane (the vertical lever arm is unobservable); fr1_xyz
                // moves along the axes with little rotation, and its 14 mono key-frame pairs
                // (5 consistent) cannot determine the translation.
                expect_weak: name.starts_with("KITTI") || name.contains("fr1_xyz ORB-SLAM2 mono"),
                time_offset_known: false,
            }),
            Err(e) => eprintln!("{name}: {e}"),
        }
    }
    println!("| case | mode | rot. error (°) | trans. error (mm) | observable (mm) | scale error (%) | δ error (ms) | δ σ (ms) | δ halves (ms, z) | 3σ rot / trans (°, mm) | weak flagged | inliers | cov. × | time (s) |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    // Optional filters: `-- [--case SUBSTRING] [--mode two-stage|joint|sliding-window]`;
    // `--vectors` prints each error's direction (stderr); `--known-offset` fixes δ at its truth.
    let args: Vec<String> = std::env::args().collect();
    let arg = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let (case_filter, mode_filter) = (arg("--case"), arg("--mode"));
    for case in cases.iter().filter(|c| case_filter.as_ref().is_none_or(|f| c.name.contains(f.as_str()))) {
        for mode in [Mode::TwoStage, Mode::Joint, Mode::SlidingWindow]
            .into_iter()
            .filter(|m| mode_filter.as_ref().is_none_or(|f| m.to_string() == *f))
        {
            let settings = PipelineSettings {
                camera_metric: case.metric && !args.iter().any(|a| a == "--estimate-scale"),
                mode,
                time_offset: if case.time_offset_known || args.iter().any(|a| a == "--known-offset") {
                    TimeOffsetMode::Fixed(case.offset)
                } else {
                    TimeOffsetMode::Auto { center_s: 0.0, range_s: 0.15 }
                },
                ..PipelineSettings::default()
            };
            let t0 = Instant::now();
            let r = calibrate_trajectories(&case.lidar, &case.camera, &settings, &mut |_| {});
            let secs = t0.elapsed().as_secs_f64();
            match r {
                Ok(r) => {
                    let e = CalibrationError::between(&case.truth, &r.extrinsic);
                    if args.iter().any(|a| a == "--vectors") {
                        // The error's direction: consistent across estimators of one sequence
                        // means the reference frame, not the calibration, is off.
                        let d = case.truth.inverse().compose(&r.extrinsic).log();
                        eprintln!(
                            "{} / {mode}: error rotation vector (camera frame, °) [{:.3} {:.3} {:.3}], translation (mm) [{:.1} {:.1} {:.1}]",
                            case.name,
                            d[0].to_degrees(),
                            d[1].to_degrees(),
                            d[2].to_degrees(),
                            1000.0 * (r.extrinsic.translation - case.truth.translation)[0],
                            1000.0 * (r.extrinsic.translation - case.truth.translation)[1],
                            1000.0 * (r.extrinsic.translation - case.truth.translation)[2],
                        );
                    }
                    let scale =
                        case.scale.map(|s| format!("{:.3}", 100.0 * (r.scales[0] / s - 1.0))).unwrap_or("–".into());
                    let (sr, st) = r.three_sigma();
                    // The translation error without its components along the weak (held)
                    // axes: what the data determine.
                    let mut observable_error = r.extrinsic.translation - case.truth.translation;
                    for w in r.weak.iter().filter(|w| !w.rotation) {
                        let a = nalgebra::Vector3::from(w.axis_lidar).normalize();
                        observable_error -= a * a.dot(&observable_error);
                    }
                    let weak: Vec<String> = r
                        .weak
                        .iter()
                        .map(|w| {
                            format!(
                                "{} [{:.2} {:.2} {:.2}]",
                                if w.rotation { "R" } else { "t" },
                                w.axis_lidar[0],
                                w.axis_lidar[1],
                                w.axis_lidar[2]
                            )
                        })
                        .collect();
                    // The split-half test of δ: both halves' errors and how far apart they are.
                    let halves = r
                        .time_offset_consistency
                        .map(|c| {
                            format!(
                                "{:.1}, {:.1} ({:.1}{})",
                                1000.0 * (c.first_s - case.offset),
                                1000.0 * (c.second_s - case.offset),
                                c.z,
                                if c.consistent() { "" } else { " INCONSISTENT" }
                            )
                        })
                        .unwrap_or("–".into());
                    let flag = if weak.is_empty() { "no".to_string() } else { weak.join(", ") };
                    let flag_ok = if r.weak.is_empty() != case.expect_weak { "" } else { " (UNEXPECTED)" };
                    println!(
                        "| {} | {} | {:.4} | {:.2} | {:.2} | {} | {:.2} | {} | {} | {:.3} / {:.1} | {}{} | {}/{} | {:.1} | {:.2} |",
                        case.name,
                        mode,
                        e.rotation_deg,
                        1000.0 * e.translation_m,
                        1000.0 * observable_error.norm(),
                        scale,
                        1000.0 * (r.time_offset - case.offset),
                        r.time_offset_std.map(|s| format!("{:.2}", 1000.0 * s)).unwrap_or("–".into()),
                        halves,
                        sr.iter().cloned().fold(0.0, f64::max),
                        1000.0 * st.iter().cloned().fold(0.0, f64::max),
                        flag,
                        flag_ok,
                        r.inliers,
                        r.pairs,
                        r.covariance_inflation,
                        secs
                    );
                }
                Err(e) => println!("| {} | {} | error: {e} | | | | | | | | | | | {:.2} |", case.name, mode, secs),
            }
        }
    }
}
