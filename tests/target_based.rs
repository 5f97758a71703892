//! Target-based calibration on a simulated board session: the extrinsic within tight bounds of
//! the truth, with covariance consistent with the error; degenerate board poses flagged by name.

use rigcal::calibrate::target_based::{calibrate_target_based, TargetError, TargetSettings, TargetView};
use rigcal_sim::board::{BoardConfig, BoardSession};
use rigcal_sim::camera::{CameraConfig, DistortionConfig, DistortionModel};
use rigcal_sim::lidar::LidarConfig;
use rigcal_sim::lio_input::default_config;
use rigcal_sim::rig::{Rig, SimulationConfig};
use rigcal_sim::scene::SceneConfig;

fn config(seed: u64, board: BoardConfig) -> SimulationConfig {
    let mut c = default_config(SceneConfig::default(), LidarConfig::default(), 10.0, seed);
    c.camera = CameraConfig {
        fx: 1000.0,
        fy: 1000.0,
        distortion: DistortionConfig {
            model: DistortionModel::Radtan,
            coefficients: vec![-0.12, 0.05, 0.0003, -0.0002],
        },
        ..CameraConfig::default()
    };
    c.camera.max_range_m = 12.0;
    c.board = Some(board);
    c
}

fn views(session: &BoardSession) -> Vec<TargetView<'_>> {
    session
        .views
        .iter()
        .map(|v| TargetView {
            image: &v.image.image.data,
            width: v.image.image.width,
            height: v.image.image.height,
            points: &v.points,
            roi: None,
        })
        .collect()
}

fn run(rig: &Rig, session: &BoardSession) -> Result<rigcal::calibrate::target_based::TargetResult, TargetError> {
    let b = &session.config;
    let ([x0, x1], [y0, y1]) = b.extent();
    calibrate_target_based(
        &session.target,
        (x1 - x0, y1 - y0),
        rig.camera.model(),
        &views(session),
        &TargetSettings::default(),
    )
}

#[test]
fn the_extrinsic_is_found_within_tight_bounds_of_the_truth() {
    for seed in [3u64, 8] {
        let cfg = config(seed, BoardConfig { distance_m: [2.0, 4.0], ..BoardConfig::default() });
        let rig = cfg.build().unwrap();
        let session = rig.board_session().unwrap().unwrap();
        let r = run(&rig, &session).unwrap();
        let e = r.lidar_camera.between(&rig.lidar_camera);
        let rot_deg = e.rotation.log().norm().to_degrees();
        let trans_mm = r.lidar_camera.translation.metric_distance(&rig.lidar_camera.translation) * 1e3;
        let e0 = r.initial.between(&rig.lidar_camera);
        let sr: Vec<f64> = (0..3).map(|i| r.covariance[(i, i)].sqrt().to_degrees()).collect();
        let st: Vec<f64> = (3..6).map(|i| r.covariance[(i, i)].sqrt() * 1e3).collect();
        eprintln!(
            "seed {seed}: {} views, error {rot_deg:.4} deg / {trans_mm:.2} mm (closed form {:.3} deg / {:.1} mm); \
             σ rot {sr:.4?} deg, σ trans {st:.2?} mm; noise {:.3} px / {:.4} m; spread {:.3}",
            r.used_views,
            e0.rotation.log().norm().to_degrees(),
            e0.translation.norm() * 1e3,
            r.pixel_sigma,
            r.range_sigma_m,
            r.normal_spread
        );
        assert_eq!(r.used_views, 8);
        assert!(rot_deg < 0.1, "rotation error {rot_deg} deg");
        assert!(trans_mm < 5.0, "translation error {trans_mm} mm");
        // The error is within 4σ per axis (tangent of the estimate).
        let xi = r.lidar_camera.between(&rig.lidar_camera).log();
        for k in 0..6 {
            let s = r.covariance[(k, k)].sqrt();
            assert!(xi[k].abs() < 4.0 * s + 1e-9, "axis {k}: error {} vs σ {s}", xi[k]);
        }
        for v in &r.views {
            assert!(v.skipped.is_none());
            assert_eq!(v.reprojection_px.len(), 108);
            assert!(v.plane_distance_m.len() > 1000);
        }
    }
}

#[test]
fn fewer_than_three_normals_and_too_few_views_are_reported() {
    let cfg =
        config(4, BoardConfig { distance_m: [2.0, 4.0], poses: 6, lidar_frames_per_pose: 2, ..BoardConfig::default() });
    let rig = cfg.build().unwrap();
    let session = rig.board_session().unwrap().unwrap();
    let ([x0, x1], [y0, y1]) = session.config.extent();
    let outline = (x1 - x0, y1 - y0);
    let v = views(&session);
    // Two board poses, each seen three times: two normals only.
    let two_normals = [v[0], v[1], v[0], v[1], v[0], v[1]];
    match calibrate_target_based(&session.target, outline, rig.camera.model(), &two_normals, &TargetSettings::default())
    {
        Err(e @ TargetError::Degenerate { usable: 6, .. }) => {
            let TargetError::Degenerate { spread, .. } = e else { unreachable!() };
            assert!(spread < 1e-3, "{spread}");
            assert!(e.to_string().contains("fewer than 3 non-parallel normals"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    // Too few views: two of them.
    match calibrate_target_based(&session.target, outline, rig.camera.model(), &v[..2], &TargetSettings::default()) {
        Err(TargetError::TooFewViews { usable: 2, needed: 3, .. }) => {}
        other => panic!("{other:?}"),
    }
    // A view without the board in the image is skipped with its reason.
    let blank = vec![0u8; v[0].image.len()];
    let mut with_blank = v.clone();
    with_blank[2].image = &blank;
    let r =
        calibrate_target_based(&session.target, outline, rig.camera.model(), &with_blank, &TargetSettings::default())
            .unwrap();
    assert_eq!(r.used_views, 5);
    assert!(r.views[2].skipped.as_deref().unwrap().starts_with("image:"), "{:?}", r.views[2].skipped);
}
