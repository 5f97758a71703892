//! The simulated calibration board: rendered corners found by the checkerboard detector at
//! sub-pixel accuracy and in board order, the board's LiDAR returns segmented automatically,
//! bad settings and partly visible boards reported.

use nalgebra::Vector2;
use rigcal_engine::SE3;
use rigcal_sensors::board_segmentation::{segment_board, RoiBox, SegmentationSettings};
use rigcal_sensors::checkerboard_detection::{detect_checkerboard, CheckerboardError};
use rigcal_sensors::factors::lidar_board_plane::fit_plane;
use rigcal_sim::board::{BoardConfig, BoardPlate, BoardScene};
use rigcal_sim::camera::{CameraConfig, DistortionConfig, DistortionModel};
use rigcal_sim::lidar::LidarConfig;
use rigcal_sim::lio_input::default_config;
use rigcal_sim::rig::SimulationConfig;
use rigcal_sim::scene::SceneConfig;
use rigcal_sim::SimulationError;

/// A garage rig with a narrow-angle camera (fx 1000 px) and Zhang et al.'s board.
fn config(seed: u64) -> SimulationConfig {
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
    // Rays beyond 12 m see the background (keeps the rendering fast).
    c.camera.max_range_m = 12.0;
    c.board = Some(BoardConfig { distance_m: [2.0, 4.0], ..BoardConfig::default() });
    c
}

#[test]
fn rendered_corners_are_detected_in_board_order_and_the_board_is_segmented() {
    let cfg = config(3);
    let rig = cfg.build().unwrap();
    let session = rig.board_session().unwrap().unwrap();
    assert_eq!(session.views.len(), 8);
    let model = rig.camera.model();
    let (rows, cols) = (9, 12);
    let board = cfg.board.as_ref().unwrap();
    let ([x0, x1], [y0, y1]) = board.extent();
    let mut sq = 0.0;
    let mut n = 0usize;
    let mut worst: f64 = 0.0;
    let mut mean = Vector2::<f64>::zeros();
    for (k, view) in session.views.iter().enumerate() {
        let img = &view.image.image;
        let det = detect_checkerboard(&img.data, img.width, img.height, rows, cols)
            .unwrap_or_else(|e| panic!("view {k}: {e}"));
        for (p, c) in session.target.points().iter().zip(&det.corners) {
            let truth = model.project_point(&view.camera_board.act(p)).unwrap();
            let e = (c - truth).norm();
            mean += c - truth;
            worst = worst.max(e);
            sq += e * e;
            n += 1;
        }
        let seg = segment_board(&view.points, x1 - x0, y1 - y0, None, &SegmentationSettings::default())
            .unwrap_or_else(|e| panic!("view {k}: {e}"));
        let on: usize = view.on_board.iter().filter(|&&b| b).count();
        eprintln!(
            "view {k}: {} points, {on} on board, seg {} pts extent {:?} rms {:.4} clusters {}; board at {:.2} m",
            view.points.len(),
            seg.indices.len(),
            seg.extent_m,
            seg.rms_m,
            seg.clusters,
            view.lidar_board.translation.norm()
        );
        let hit = seg.indices.iter().filter(|&&i| view.on_board[i]).count();
        assert!(on > 200, "view {k}: only {on} board returns");
        assert!(hit as f64 >= 0.97 * seg.indices.len() as f64, "view {k}: {hit} of {} on the board", seg.indices.len());
        assert!(hit as f64 >= 0.95 * on as f64, "view {k}: {hit} of {on} board returns found");
        let truth_normal = view.lidar_board.rotation.act(&nalgebra::Vector3::z());
        // The segmented plane is the plane of the true board returns (whose least-squares normal
        // is itself biased by the range noise along oblique rays, up to ~0.5 deg: see
        // LidarBoardRayFactor) and near the true one.
        let truth_pts: Vec<_> = (0..view.points.len()).filter(|&i| view.on_board[i]).map(|i| view.points[i]).collect();
        let truth_fit = fit_plane(&truth_pts).unwrap();
        let deg = |a: &nalgebra::Vector3<f64>, b: &nalgebra::Vector3<f64>| a.dot(b).abs().min(1.0).acos().to_degrees();
        assert!(
            deg(&seg.plane.normal, &truth_fit.normal) < 0.05,
            "view {k}: {} deg",
            deg(&seg.plane.normal, &truth_fit.normal)
        );
        assert!(deg(&seg.plane.normal, &truth_normal) < 1.0, "view {k}: {} deg", deg(&seg.plane.normal, &truth_normal));
    }
    let rms = (sq / n as f64).sqrt();
    let mean = mean / n as f64;
    eprintln!(
        "corner error vs rendered truth: RMS {rms:.4} px, max {worst:.4} px, mean ({:.4}, {:.4}) px over {n} corners",
        mean.x, mean.y
    );
    assert!(mean.norm() < 0.05, "biased corners: mean {mean:?}");
    assert!(rms < 0.2, "RMS {rms} px");
    assert!(worst < 0.6, "max {worst} px");
}

#[test]
fn the_session_is_deterministic_and_bad_settings_are_named() {
    let mut cfg = config(5);
    cfg.camera.supersampling = 1;
    cfg.board.as_mut().unwrap().lidar_frames_per_pose = 1;
    let a = cfg.build().unwrap().board_session().unwrap().unwrap();
    let b = cfg.build().unwrap().board_session().unwrap().unwrap();
    for (va, vb) in a.views.iter().zip(&b.views) {
        assert_eq!(va.image.image, vb.image.image);
        if va.points != vb.points {
            let d = va.points.iter().zip(&vb.points).filter(|(a, b)| a != b).count();
            panic!("{} vs {} points, {d} differ", va.points.len(), vb.points.len());
        }
        assert_eq!(va.camera_board.translation, vb.camera_board.translation);
    }
    // The normals differ: no two poses within 5 degrees.
    for (i, va) in a.views.iter().enumerate() {
        for vb in &a.views[i + 1..] {
            let (na, nb) = (
                va.camera_board.rotation.act(&nalgebra::Vector3::z()),
                vb.camera_board.rotation.act(&nalgebra::Vector3::z()),
            );
            assert!(na.dot(&nb) < (5.0f64).to_radians().cos());
        }
    }
    for (board, field) in [
        (BoardConfig { poses: 5, ..BoardConfig::default() }, "board.poses"),
        (BoardConfig { distance_m: [3.0, 2.0], ..BoardConfig::default() }, "board.distance_m"),
        (BoardConfig { squares_x: 2, ..BoardConfig::default() }, "board.squares_x"),
        (BoardConfig { white_albedo: 0.1, ..BoardConfig::default() }, "board.white_albedo"),
    ] {
        let mut c = config(1);
        c.board = Some(board);
        match c.build() {
            Err(SimulationError::Config { field: f, .. }) => assert_eq!(f, field),
            Err(e) => panic!("{e}"),
            Ok(_) => panic!("{field} accepted"),
        }
    }
    // A [board] table in TOML.
    let toml_text = "squares_x = 9\nsquares_y = 7\nsquare_size_m = 0.08\nposes = 6\n";
    let parsed: BoardConfig = toml::from_str(toml_text).unwrap();
    assert_eq!(parsed.target().unwrap().len(), 8 * 6);
}

#[test]
fn a_partly_visible_board_and_a_missing_board_are_errors() {
    let mut cfg = config(4);
    cfg.camera.supersampling = 1;
    cfg.board.as_mut().unwrap().poses = 6;
    let rig = cfg.build().unwrap();
    let session = rig.board_session().unwrap().unwrap();
    let board = cfg.board.as_ref().unwrap();
    // Shift the first pose sideways until half the board leaves the image.
    let view = &session.views[0];
    let shifted =
        SE3::new(view.camera_board.rotation, view.camera_board.translation + nalgebra::Vector3::new(1.0, 0.0, 0.0));
    let plate = BoardPlate::new(board, session.world_camera.compose(&shifted));
    let scene = BoardScene { scene: &rig.scene, plate: &plate };
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
    let img = rig.camera.render(&scene, &|_| session.world_camera, 0.0, &mut rng).image;
    match detect_checkerboard(&img.data, img.width, img.height, 9, 12) {
        Err(CheckerboardError::Partial { found, expected: 108, .. }) => assert!(found < 108),
        Err(CheckerboardError::NotFound { .. }) => {}
        other => panic!("{other:?}"),
    }
    // No board at all.
    let bare = rig.camera.render(&rig.scene, &|_| session.world_camera, 0.0, &mut rng).image;
    assert!(detect_checkerboard(&bare.data, bare.width, bare.height, 9, 12).is_err());
    // Wrong buffer size.
    assert!(matches!(
        detect_checkerboard(&bare.data[1..], bare.width, bare.height, 9, 12),
        Err(CheckerboardError::BadImage { .. })
    ));
    // The LiDAR: an ROI that excludes the board finds nothing board-sized.
    let ([x0, x1], [y0, y1]) = board.extent();
    let roi = RoiBox { min: [-1.0, -1.0, -1.0], max: [1.0, 1.0, 1.0] };
    let e = segment_board(&view.points, x1 - x0, y1 - y0, Some(&roi), &SegmentationSettings::default()).unwrap_err();
    assert!(e.to_string().contains("inside the ROI"), "{e}");
    // A board of another size is not mistaken for this one: a 2.0 × 1.5 m plate is either not
    // found or is a patch of the scene (the view at the walk's end pose has such walls), never
    // the board's returns.
    match segment_board(&view.points, 2.0, 1.5, None, &SegmentationSettings::default()) {
        Err(_) => {}
        Ok(seg) => {
            let on = seg.indices.iter().filter(|&&i| view.on_board[i]).count();
            assert!(on * 10 < seg.indices.len().max(1), "{on} of {} points are the board's", seg.indices.len());
        }
    }
}
