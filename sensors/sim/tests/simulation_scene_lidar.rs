//! Scenes (garage, corridor) and LiDAR scan models of the rig simulator.

use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rigcal_engine::{SE3, SO3};
use rigcal_io::scan::LidarFrame;
use rigcal_sim::lidar::{LidarConfig, LidarModel, LivoxHorizonConfig, SpinningConfig};
use rigcal_sim::scene::{CorridorConfig, Face, GarageConfig, PillarShape, Primitive, Scene, SceneConfig, Surface};
use rigcal_sim::{RayCaster, SimulationError};

fn garage() -> Scene {
    Scene::build(&SceneConfig::Garage(GarageConfig::default()), 7).unwrap()
}

fn corridor() -> Scene {
    Scene::build(&SceneConfig::Corridor(CorridorConfig::default()), 11).unwrap()
}

/// A rig moving at `v` and turning at `ω` (world frame) from `p0` with heading `yaw0`.
fn moving_pose(p0: Vector3<f64>, yaw0: f64, t0: f64) -> impl Fn(f64) -> SE3 + Sync {
    let v = Vector3::new(1.2, 0.4, 0.05);
    let w = Vector3::new(0.3, -0.2, 0.9);
    move |t: f64| {
        let dt = t - t0;
        SE3::new(SO3::exp(&(w * dt)).compose(&SO3::exp(&Vector3::new(0.0, 0.0, yaw0))), p0 + v * dt)
    }
}

fn livox(noise: f64, dropout: f64) -> LidarModel {
    LidarModel::new(&LidarConfig::LivoxHorizon(LivoxHorizonConfig {
        range_noise_m: noise,
        dropout_probability: dropout,
        ..Default::default()
    }))
    .unwrap()
}

fn spinning(noise: f64, dropout: f64) -> LidarModel {
    LidarModel::new(&LidarConfig::Spinning(SpinningConfig {
        range_noise_m: noise,
        dropout_probability: dropout,
        ..Default::default()
    }))
    .unwrap()
}

fn config_field(e: SimulationError) -> String {
    match e {
        SimulationError::Config { field, .. } => field,
        other => panic!("expected a config error, got {other}"),
    }
}

fn assert_close(a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol, "{a} vs {b} (tol {tol})");
}

fn assert_vec_close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) {
    assert!((a - b).norm() <= tol, "{a:?} vs {b:?}");
}

// --- primitives ------------------------------------------------------------------------------

#[test]
fn cuboid_hits_from_outside_and_inside() {
    let concrete = Surface::Concrete { base: 0.5 };
    let b = Primitive::cuboid(Vector3::new(0.0, 0.0, 1.0), Vector3::new(1.0, 1.0, 1.0), 0.0, concrete);
    let x = Vector3::x();
    let h = b.intersect(&Vector3::new(-5.0, 0.2, 1.3), &x, 100.0).unwrap();
    assert_close(h.distance, 4.0, 1e-12);
    assert_vec_close(&h.normal, &-x, 1e-12);
    assert_eq!(h.face, Face::Side);
    // From inside: the exit face, normal towards the origin.
    let h = b.intersect(&Vector3::new(0.0, 0.0, 1.0), &x, 100.0).unwrap();
    assert_close(h.distance, 1.0, 1e-12);
    assert_vec_close(&h.normal, &-x, 1e-12);
    // From above: the top face.
    let h = b.intersect(&Vector3::new(0.3, -0.4, 5.0), &-Vector3::z(), 100.0).unwrap();
    assert_close(h.distance, 3.0, 1e-12);
    assert_vec_close(&h.normal, &Vector3::z(), 1e-12);
    assert_eq!(h.face, Face::Top);
    // Beyond max_distance, missing, grazing just outside / just inside.
    assert!(b.intersect(&Vector3::new(-5.0, 0.0, 1.0), &x, 3.9).is_none());
    assert!(b.intersect(&Vector3::new(-5.0, 2.0, 1.0), &x, 100.0).is_none());
    assert!(b.intersect(&Vector3::new(-5.0, 1.0 + 1e-9, 1.0), &x, 100.0).is_none());
    assert!(b.intersect(&Vector3::new(-5.0, 1.0 - 1e-9, 1.0), &x, 100.0).is_some());
    // Pointing away.
    assert!(b.intersect(&Vector3::new(-5.0, 0.0, 1.0), &-x, 100.0).is_none());
}

#[test]
fn yawed_cuboid_matches_the_analytic_face() {
    let b = Primitive::cuboid(
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(1.0, 1.0, 1.0),
        std::f64::consts::FRAC_PI_4,
        Surface::Concrete { base: 0.5 },
    );
    // The face v·p = 1 with v = (−sin 45°, cos 45°): the ray y = 0.3 enters at x = 0.3 − √2.
    let h = b.intersect(&Vector3::new(-5.0, 0.3, 1.0), &Vector3::x(), 100.0).unwrap();
    assert_close(h.distance, 5.0 + 0.3 - 2f64.sqrt(), 1e-12);
    let s = std::f64::consts::FRAC_1_SQRT_2;
    assert_vec_close(&h.normal, &Vector3::new(-s, s, 0.0), 1e-12);
    let p = Vector3::new(-5.0 + h.distance, 0.3, 1.0);
    assert!(b.distance_to_surface(&p) < 1e-12);
    // Misses past the rotated corner at y = √2.
    assert!(b.intersect(&Vector3::new(-5.0, 1.42, 1.0), &Vector3::x(), 100.0).is_none());
    assert!(b.intersect(&Vector3::new(-5.0, 1.41, 1.0), &Vector3::x(), 100.0).is_some());
}

#[test]
fn cylinder_hits_side_caps_and_tangents() {
    let c = Primitive::cylinder(Vector2::zeros(), 1.0, 0.0, 2.0, Surface::Concrete { base: 0.5 });
    let x = Vector3::x();
    let h = c.intersect(&Vector3::new(-5.0, 0.0, 1.0), &x, 100.0).unwrap();
    assert_close(h.distance, 4.0, 1e-12);
    assert_vec_close(&h.normal, &-x, 1e-12);
    assert_eq!(h.face, Face::Side);
    let h = c.intersect(&Vector3::new(0.0, 0.0, 1.0), &x, 100.0).unwrap();
    assert_close(h.distance, 1.0, 1e-12);
    assert_vec_close(&h.normal, &-x, 1e-12);
    // Cap from above and from inside.
    let h = c.intersect(&Vector3::new(0.5, 0.0, 5.0), &-Vector3::z(), 100.0).unwrap();
    assert_close(h.distance, 3.0, 1e-12);
    assert_vec_close(&h.normal, &Vector3::z(), 1e-12);
    assert_eq!(h.face, Face::Top);
    let d = Vector3::new(0.3, 0.0, 0.95).normalize();
    let h = c.intersect(&Vector3::new(0.0, 0.0, 1.0), &d, 100.0).unwrap();
    assert_close(h.distance, 1.0 / d.z, 1e-12);
    assert_vec_close(&h.normal, &-Vector3::z(), 1e-12);
    // Near-tangent rays.
    let y = 0.999;
    let h = c.intersect(&Vector3::new(-5.0, y, 1.0), &x, 100.0).unwrap();
    assert_close(h.distance, 5.0 - (1.0 - y * y).sqrt(), 1e-9);
    assert!(c.intersect(&Vector3::new(-5.0, 1.0 + 1e-6, 1.0), &x, 100.0).is_none());
    // Above the top: misses the side.
    assert!(c.intersect(&Vector3::new(-5.0, 0.0, 2.1), &x, 100.0).is_none());
    // Unsigned distance to the surface.
    assert_close(c.distance_to_surface(&Vector3::new(0.0, 0.0, 1.0)), 1.0, 1e-12);
    assert_close(c.distance_to_surface(&Vector3::new(3.0, 0.0, 1.0)), 2.0, 1e-12);
    assert_close(c.distance_to_surface(&Vector3::new(4.0, 0.0, 6.0)), 5.0, 1e-12);
}

#[test]
fn room_is_seen_from_inside() {
    let r = Primitive::room(Vector3::zeros(), Vector3::new(10.0, 5.0, 3.0), Surface::Paint { base: 0.7 })
        .with_bottom(Surface::TileFloor);
    let o = Vector3::new(2.0, 2.0, 1.0);
    let h = r.intersect(&o, &-Vector3::z(), 100.0).unwrap();
    assert_close(h.distance, 1.0, 1e-12);
    assert_vec_close(&h.normal, &Vector3::z(), 1e-12);
    assert_eq!(h.face, Face::Bottom);
    assert_eq!(r.surface(h.face), Surface::TileFloor);
    let h = r.intersect(&o, &Vector3::x(), 100.0).unwrap();
    assert_close(h.distance, 8.0, 1e-12);
    assert_vec_close(&h.normal, &-Vector3::x(), 1e-12);
    let h = r.intersect(&o, &Vector3::z(), 100.0).unwrap();
    assert_eq!(h.face, Face::Top);
    assert_close(r.distance_to_surface(&o), 1.0, 1e-12);
}

// --- scenes ----------------------------------------------------------------------------------

/// Random rays from random origins (inside and around the scene): the grid and brute force agree.
fn check_grid_matches_brute_force(scene: &Scene, seed: u64) {
    let b = scene.bounds();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut hits = 0;
    for k in 0..20_000 {
        let margin = if k % 10 == 0 { 3.0 } else { 0.0 };
        let o = Vector3::new(
            rng.random_range(b.min.x - margin..b.max.x + margin),
            rng.random_range(b.min.y - margin..b.max.y + margin),
            rng.random_range(b.min.z + 0.01..b.max.z - 0.01),
        );
        let d = loop {
            let d = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
            if d.norm() > 0.1 && d.norm() < 1.0 {
                break d.normalize();
            }
        };
        let max_range = if k % 7 == 0 { 3.0 } else { 200.0 };
        let g = scene.cast(&o, &d, max_range);
        let f = scene.cast_brute_force(&o, &d, max_range);
        match (g, f) {
            (None, None) => {}
            (Some(g), Some(f)) => {
                hits += 1;
                assert!(
                    (g.distance - f.distance).abs() < 1e-9,
                    "ray {k}: grid {} vs brute force {}",
                    g.distance,
                    f.distance
                );
                assert!(scene.distance_to_surface(&g.point) < 1e-9);
                assert!((0.0..=1.0).contains(&g.albedo));
                assert!(g.normal.dot(&d) <= 0.0);
                assert!((g.normal.norm() - 1.0).abs() < 1e-12);
            }
            (g, f) => panic!("ray {k} from {o:?} along {d:?}: grid {g:?}, brute force {f:?}"),
        }
    }
    assert!(hits > 15_000, "{hits} hits");
}

#[test]
fn garage_grid_cast_matches_brute_force() {
    check_grid_matches_brute_force(&garage(), 1);
    let round =
        Scene::build(&SceneConfig::Garage(GarageConfig { pillar_shape: PillarShape::Round, ..Default::default() }), 3)
            .unwrap();
    check_grid_matches_brute_force(&round, 2);
}

#[test]
fn corridor_grid_cast_matches_brute_force() {
    check_grid_matches_brute_force(&corridor(), 3);
}

#[test]
fn scenes_have_the_expected_size_and_are_sync() {
    fn is_sync<T: Sync>(_: &T) {}
    let g = garage();
    is_sync(&g);
    let b = g.bounds();
    assert_vec_close(&b.min, &Vector3::zeros(), 1e-12);
    assert_vec_close(&b.max, &Vector3::new(48.0, 32.0, 2.8), 1e-12);
    assert!((100..1000).contains(&g.primitives_len()), "{}", g.primitives_len());
    let c = corridor();
    let b = c.bounds();
    assert_close(b.max.x - b.min.x, 32.0 + 2.0 * 6.0, 1e-12);
    assert_close(b.max.z, 2.7, 1e-12);
    assert!((100..1000).contains(&c.primitives_len()), "{}", c.primitives_len());
    // Every ray from inside ends on a surface.
    let o = Vector3::new(24.0, 8.0, 1.5);
    assert!(g.cast(&o, &Vector3::z(), 100.0).is_some());
    // Some bays are empty, most hold cars (different seeds place them differently).
    let other = Scene::build(&SceneConfig::Garage(GarageConfig::default()), 8).unwrap();
    assert_ne!(g.primitives(), other.primitives());
}

#[test]
fn walk_paths_keep_clear_of_obstacles() {
    for scene in [garage(), corridor()] {
        let path = scene.walk_path();
        assert!(path.len() >= 8);
        for p in &path {
            assert!(scene.is_free(p, 1.0), "waypoint {p:?} clearance {}", scene.clearance(p));
        }
        for k in 0..path.len() {
            let (a, b) = (path[k], path[(k + 1) % path.len()]);
            let len = (b - a).norm();
            assert!(len > 1e-6 && len <= 2.5, "segment {k} of {len} m");
            let n = (len / 0.05).ceil() as usize;
            for s in 0..=n {
                let p = a + (b - a) * (s as f64 / n as f64);
                assert!(scene.is_free(&p, 1.0), "segment {k} at {p:?}: clearance {}", scene.clearance(&p));
            }
            // No primitive between the waypoints at ankle, hip and head height.
            let dir = (b - a) / len;
            for z in [0.1, 1.0, 1.9] {
                let o = Vector3::new(a.x, a.y, z);
                let d = Vector3::new(dir.x, dir.y, 0.0);
                if let Some(h) = scene.cast(&o, &d, len + 1.0) {
                    assert!(h.distance > len + 0.99, "segment {k} blocked at {} m", h.distance);
                }
            }
        }
    }
}

#[test]
fn clearance_sees_obstacles_but_not_beams() {
    let g = garage();
    // Outside the room: no clearance; a point in a pillar strip (inside a pillar) is not free.
    assert_eq!(g.clearance(&Vector2::new(-1.0, 5.0)), 0.0);
    let pillar =
        g.primitives().iter().find(|p| matches!(p.surface(Face::Side), Surface::Pillar)).expect("a pillar").bounds();
    let c = (pillar.min + pillar.max) * 0.5;
    assert_eq!(g.clearance(&c.xy()), 0.0);
    assert!(!g.is_free(&c.xy(), 0.1));
    // Beams hang above head height: under a beam, between pillars, in an aisle is free.
    assert!(g.is_free(&Vector2::new(c.x, 8.0), 1.0));
}

#[test]
fn texture_varies_at_small_scales_and_follows_the_contrast() {
    let stats = |contrast: f64| {
        let s =
            Scene::build(&SceneConfig::Garage(GarageConfig { texture_contrast: contrast, ..Default::default() }), 7)
                .unwrap();
        // A 2 m × 2 m patch of aisle floor and one of the end wall, sampled every 2 cm: the mean
        // standard deviation within a patch, and the mean change between neighbouring samples.
        let (mut std, mut step) = (0.0, 0.0);
        for (o, d, du, dv) in [
            (Vector3::new(20.0, 7.0, 1.5), -Vector3::z(), Vector3::x(), Vector3::y()),
            (Vector3::new(2.0, 12.0, 0.2), -Vector3::x(), Vector3::y(), Vector3::z()),
        ] {
            let mut values = Vec::new();
            let mut steps = Vec::new();
            for i in 0..100 {
                let mut prev: Option<f64> = None;
                for j in 0..100 {
                    let p = o + du * (0.02 * j as f64) + dv * (0.02 * i as f64);
                    let a = s.cast(&p, &d, 50.0).unwrap().albedo;
                    if let Some(q) = prev {
                        steps.push((a - q).abs());
                    }
                    prev = Some(a);
                    values.push(a);
                }
            }
            let mean = values.iter().sum::<f64>() / values.len() as f64;
            std += 0.5 * (values.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / values.len() as f64).sqrt();
            step += 0.5 * steps.iter().sum::<f64>() / steps.len() as f64;
        }
        (std, step)
    };
    let (std1, step1) = stats(1.0);
    let (std01, step01) = stats(0.1);
    let (std0, step0) = stats(0.0);
    assert!(std1 > 0.05, "std {std1}");
    assert!(step1 > 0.01, "2 cm step {step1}");
    assert!(std01 < 0.2 * std1 && std01 > 0.02 * std1, "std {std01} vs {std1}");
    assert!(step01 < 0.2 * step1 && step01 > 0.0);
    // Zero contrast: each surface is uniform (floor and wall differ).
    assert!(step0 < 1e-12, "{step0} {std0}");
}

// --- LiDAR -----------------------------------------------------------------------------------

/// Points back to the world with the pose at each point's own time.
fn world_points(frame: &LidarFrame, pose_at: &dyn Fn(f64) -> SE3) -> Vec<(Vector3<f64>, f64)> {
    frame
        .points
        .iter()
        .zip(&frame.time_offsets_s)
        .map(|(p, &dt)| {
            let p = p.cast::<f64>();
            (pose_at(frame.stamp_s + dt as f64).act(&p), p.norm())
        })
        .collect()
}

#[test]
fn noise_free_points_lie_on_the_surfaces_despite_motion() {
    for (scene, model) in
        [(garage(), livox(0.0, 0.0)), (corridor(), spinning(0.0, 0.0)), (garage(), spinning(0.0, 0.0))]
    {
        let start = scene.walk_path()[0];
        let t0 = 12.3;
        let pose_at = moving_pose(Vector3::new(start.x, start.y, 1.4), 0.4, t0);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let frame = model.scan(&scene, 3, t0, &pose_at, &mut rng);
        assert_eq!(frame.len(), model.points_per_frame(), "all rays return inside a closed scene");
        let mut skewed_error = 0.0f64;
        for (k, (p, range)) in world_points(&frame, &pose_at).iter().enumerate() {
            // f32 storage of the LiDAR-frame point: ≤ ½ ulp per component.
            let d = scene.distance_to_surface(p);
            assert!(d < 1e-6 + 1.2e-7 * range, "point {k} at {range} m is {d} m off the surface");
            // With the frame-start pose for every point (no per-point time) it would be off.
            let q = pose_at(frame.stamp_s).act(&frame.points[k].cast::<f64>());
            skewed_error = skewed_error.max(scene.distance_to_surface(&q));
        }
        assert!(skewed_error > 0.05, "motion during the frame should matter ({skewed_error})");
    }
}

#[test]
fn range_noise_has_the_configured_spread() {
    let scene = garage();
    let sigma = 0.02;
    let model = livox(sigma, 0.0);
    let start = scene.walk_path()[3];
    let pose_at = moving_pose(Vector3::new(start.x, start.y, 1.4), 0.0, 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let frame = model.scan(&scene, 0, 0.0, &pose_at, &mut rng);
    let (mut along, mut off, mut n) = (0.0, 0.0, 0.0);
    for (k, p) in frame.points.iter().enumerate() {
        let p = p.cast::<f64>();
        let pose = pose_at(frame.stamp_s + frame.time_offsets_s[k] as f64);
        let dir = pose.rotation.act(&p.normalize());
        let truth = scene.cast(&pose.translation, &dir, 300.0).unwrap();
        along += (p.norm() - truth.distance).powi(2);
        off += scene.distance_to_surface(&pose.act(&p)).powi(2);
        n += 1.0;
    }
    let rms_along = (along / n).sqrt();
    let rms_off = (off / n).sqrt();
    assert!((rms_along - sigma).abs() < 0.15 * sigma, "range RMS {rms_along}");
    // The distance to the surface is the range error times the cosine of the incidence.
    assert!(rms_off <= rms_along * 1.001 && rms_off > 0.3 * sigma, "surface RMS {rms_off}");
}

fn azimuth_elevation(p: &Vector3<f32>) -> (f64, f64) {
    let p = p.cast::<f64>();
    (p.y.atan2(p.x), p.z.atan2(p.x.hypot(p.y)))
}

#[test]
fn livox_frame_has_its_points_inside_the_fov() {
    let scene = garage();
    let cfg = LivoxHorizonConfig::default();
    let model = livox(0.02, cfg.dropout_probability);
    let start = scene.walk_path()[0];
    let pose_at = moving_pose(Vector3::new(start.x, start.y, 1.4), 0.0, 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let frame = model.scan(&scene, 0, 0.0, &pose_at, &mut rng);
    let n = cfg.points_per_frame as f64;
    let p = cfg.dropout_probability;
    let expected = n * (1.0 - p);
    let sd = (n * p * (1.0 - p)).sqrt();
    assert!((frame.len() as f64 - expected).abs() < 5.0 * sd, "{} points, expected {expected}", frame.len());
    let (h, v) = (cfg.horizontal_fov_deg.to_radians() / 2.0, cfg.vertical_fov_deg.to_radians() / 2.0);
    for pt in &frame.points {
        let (az, el) = azimuth_elevation(pt);
        assert!(az.abs() <= h + 1e-5 && el.abs() <= v + 1e-5, "({az}, {el}) outside the FoV");
        let r = pt.norm() as f64;
        assert!(r >= cfg.min_range_m && r <= cfg.max_range_m);
    }
    // The pattern fills the FoV: points reach near every edge.
    let az: Vec<f64> = frame.points.iter().map(|p| azimuth_elevation(p).0).collect();
    let el: Vec<f64> = frame.points.iter().map(|p| azimuth_elevation(p).1).collect();
    let max = |v: &[f64]| v.iter().cloned().fold(f64::MIN, f64::max);
    let min = |v: &[f64]| v.iter().cloned().fold(f64::MAX, f64::min);
    assert!(max(&az) > 0.97 * h && min(&az) < -0.97 * h);
    assert!(max(&el) > 0.97 * v && min(&el) < -0.97 * v);
    // Times spread over the whole frame, in firing order; rings are the five heads.
    let period = model.frame_period_s() as f32;
    assert!(frame.time_offsets_s.windows(2).all(|w| w[0] <= w[1]));
    assert!(frame.time_offsets_s.iter().all(|&t| (0.0..period).contains(&t)));
    assert!(*frame.time_offsets_s.last().unwrap() > 0.99 * period);
    assert!(frame.rings.iter().all(|&r| r < 5));
    assert!(frame.intensities.iter().all(|&i| (0.0..=1.0).contains(&i)));
    assert!(frame.intensities.iter().any(|&i| i > 0.3));
}

#[test]
fn livox_pattern_is_non_repetitive() {
    let model = livox(0.0, 0.0);
    let cfg = LivoxHorizonConfig::default();
    let (h, v) = (cfg.horizontal_fov_deg.to_radians() / 2.0, cfg.vertical_fov_deg.to_radians() / 2.0);
    // Coverage of a 0.4° direction grid over the FoV by 1, 2, 4, 8 integrated frames.
    let cell = 0.4f64.to_radians();
    let (nx, ny) = ((2.0 * h / cell).ceil() as usize, (2.0 * v / cell).ceil() as usize);
    let mut covered = vec![false; nx * ny];
    let mut coverage = Vec::new();
    for frame in 0..8u64 {
        for f in model.firing_pattern(frame) {
            let d = f.direction;
            let (az, el) = (d.y.atan2(d.x), d.z.atan2(d.x.hypot(d.y)));
            let ix = (((az + h) / cell) as usize).min(nx - 1);
            let iy = (((el + v) / cell) as usize).min(ny - 1);
            covered[iy * nx + ix] = true;
        }
        if [1, 2, 4, 8].contains(&(frame + 1)) {
            coverage.push(covered.iter().filter(|&&c| c).count() as f64 / covered.len() as f64);
        }
    }
    for w in coverage.windows(2) {
        assert!(w[1] > w[0] + 0.01, "coverage {coverage:?}");
    }
    assert!(coverage[3] > coverage[0] + 0.15, "coverage {coverage:?}");
    // Consecutive frames fire in different directions.
    let (a, b) = (model.firing_pattern(0), model.firing_pattern(1));
    let same = a.iter().zip(&b).filter(|(x, y)| (x.direction - y.direction).norm() < 1e-4).count();
    assert!(same < a.len() / 100, "{same} repeated directions");
}

#[test]
fn spinning_frame_has_32_rings_sweeping_360_degrees() {
    let scene = corridor();
    let cfg = SpinningConfig::default();
    let model = spinning(0.02, 0.02);
    assert_eq!(model.points_per_frame(), 32 * 1800);
    assert_eq!(model.rings(), 32);
    let start = scene.walk_path()[2];
    let pose_at = moving_pose(Vector3::new(start.x, start.y, 1.4), 0.0, 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let frame = model.scan(&scene, 0, 0.0, &pose_at, &mut rng);
    let mut seen = [false; 32];
    let (lo, hi) = (cfg.vertical_fov_min_deg.to_radians(), cfg.vertical_fov_max_deg.to_radians());
    for (p, &ring) in frame.points.iter().zip(&frame.rings) {
        seen[ring as usize] = true;
        let el = azimuth_elevation(p).1;
        let expected = lo + (hi - lo) * ring as f64 / 31.0;
        assert!((el - expected).abs() < 1e-5, "ring {ring}: elevation {el} vs {expected}");
    }
    assert!(seen.iter().all(|&s| s));
    // The azimuth sweeps clockwise over the frame: early points behind, mid-frame points ahead.
    let period = model.frame_period_s() as f32;
    let mid: Vec<f64> = frame
        .points
        .iter()
        .zip(&frame.time_offsets_s)
        .filter(|(_, &t)| (t - period / 2.0).abs() < 0.001)
        .map(|(p, _)| azimuth_elevation(p).0)
        .collect();
    assert!(!mid.is_empty() && mid.iter().all(|a| a.abs() < 0.1), "{mid:?}");
}

#[test]
fn same_seed_gives_identical_frames() {
    let scene = garage();
    let again = garage();
    assert_eq!(scene.primitives(), again.primitives());
    let model = livox(0.02, 0.02);
    let start = scene.walk_path()[5];
    let pose_at = moving_pose(Vector3::new(start.x, start.y, 1.4), 1.0, 0.0);
    let scan = |seed: u64, frame: u64| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        model.scan(&scene, frame, 0.1 * frame as f64, &pose_at, &mut rng)
    };
    let a = scan(42, 2);
    assert_eq!(a, scan(42, 2));
    assert_ne!(a, scan(43, 2));
    assert_ne!(a.points, scan(42, 3).points);
    // Built scenes are identical for the same seed.
    let c1 = corridor();
    assert_eq!(c1.primitives(), corridor().primitives());
}

// --- configuration ---------------------------------------------------------------------------

#[test]
fn bad_scene_settings_name_the_field() {
    let bad = |c: GarageConfig| config_field(Scene::build(&SceneConfig::Garage(c), 0).unwrap_err());
    assert_eq!(bad(GarageConfig { length_m: -5.0, ..Default::default() }), "scene.length_m");
    assert_eq!(bad(GarageConfig { height_m: f64::NAN, ..Default::default() }), "scene.height_m");
    assert_eq!(bad(GarageConfig { width_m: 20.0, ..Default::default() }), "scene.width_m");
    assert_eq!(bad(GarageConfig { bays_per_span: 0, ..Default::default() }), "scene.bays_per_span");
    assert_eq!(bad(GarageConfig { occupancy: 1.5, ..Default::default() }), "scene.occupancy");
    assert_eq!(bad(GarageConfig { texture_contrast: -0.1, ..Default::default() }), "scene.texture_contrast");
    assert_eq!(bad(GarageConfig { length_m: 12.0, ..Default::default() }), "scene.length_m");
    let bad = |c: CorridorConfig| config_field(Scene::build(&SceneConfig::Corridor(c), 0).unwrap_err());
    assert_eq!(bad(CorridorConfig { width_m: 0.0, ..Default::default() }), "scene.width_m");
    assert_eq!(bad(CorridorConfig { length_m: -1.0, ..Default::default() }), "scene.length_m");
    assert_eq!(bad(CorridorConfig { door_height_m: 3.0, ..Default::default() }), "scene.door_height_m");
    assert_eq!(bad(CorridorConfig { room_depth_m: 0.0, ..Default::default() }), "scene.room_depth_m");
}

#[test]
fn bad_lidar_settings_name_the_field() {
    let bad = |c: LidarConfig| config_field(LidarModel::new(&c).unwrap_err());
    let livox = |c: LivoxHorizonConfig| LidarConfig::LivoxHorizon(c);
    assert_eq!(bad(livox(LivoxHorizonConfig { points_per_frame: 0, ..Default::default() })), "lidar.points_per_frame");
    assert_eq!(
        bad(livox(LivoxHorizonConfig { horizontal_fov_deg: 200.0, ..Default::default() })),
        "lidar.horizontal_fov_deg"
    );
    assert_eq!(
        bad(livox(LivoxHorizonConfig { vertical_fov_deg: 0.0, ..Default::default() })),
        "lidar.vertical_fov_deg"
    );
    assert_eq!(bad(livox(LivoxHorizonConfig { rate_hz: 0.0, ..Default::default() })), "lidar.rate_hz");
    assert_eq!(bad(livox(LivoxHorizonConfig { range_noise_m: -0.1, ..Default::default() })), "lidar.range_noise_m");
    assert_eq!(
        bad(livox(LivoxHorizonConfig { dropout_probability: 1.5, ..Default::default() })),
        "lidar.dropout_probability"
    );
    assert_eq!(bad(livox(LivoxHorizonConfig { max_range_m: 0.3, ..Default::default() })), "lidar.max_range_m");
    let spin = |c: SpinningConfig| LidarConfig::Spinning(c);
    assert_eq!(bad(spin(SpinningConfig { channels: 0, ..Default::default() })), "lidar.channels");
    assert_eq!(
        bad(spin(SpinningConfig { vertical_fov_max_deg: -20.0, ..Default::default() })),
        "lidar.vertical_fov_max_deg"
    );
    assert_eq!(
        bad(spin(SpinningConfig { horizontal_resolution_deg: 0.0, ..Default::default() })),
        "lidar.horizontal_resolution_deg"
    );
}

#[test]
fn configs_deserialize_with_defaults_and_reject_unknown_fields() {
    let s: SceneConfig =
        serde_json::from_str(r#"{"kind": "corridor", "length_m": 20.0, "texture_contrast": 0.1}"#).unwrap();
    match &s {
        SceneConfig::Corridor(c) => {
            assert_eq!(c.length_m, 20.0);
            assert_eq!(c.width_m, CorridorConfig::default().width_m);
        }
        other => panic!("{other:?}"),
    }
    assert!(Scene::build(&s, 0).is_ok());
    let g: SceneConfig = serde_json::from_str(r#"{"kind": "garage", "pillar_shape": "round"}"#).unwrap();
    assert!(matches!(g, SceneConfig::Garage(GarageConfig { pillar_shape: PillarShape::Round, .. })));
    assert!(serde_json::from_str::<SceneConfig>(r#"{"kind": "garage", "lenght_m": 20.0}"#).is_err());
    assert!(serde_json::from_str::<SceneConfig>(r#"{"kind": "castle"}"#).is_err());
    let l: LidarConfig = serde_json::from_str(r#"{"model": "spinning", "channels": 16}"#).unwrap();
    assert_eq!(LidarModel::new(&l).unwrap().rings(), 16);
    let l: LidarConfig = serde_json::from_str(r#"{"model": "livox_horizon"}"#).unwrap();
    assert_eq!(l, LidarConfig::LivoxHorizon(LivoxHorizonConfig::default()));
    assert!(serde_json::from_str::<LidarConfig>(r#"{"model": "livox_horizon", "chanels": 3}"#).is_err());
    // Round trip.
    let back: SceneConfig = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
    assert_eq!(back, s);
}

fn cpu_ns() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat").unwrap().split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn zz_timing_adhoc() {
    for scene in [garage(), corridor()] {
        let path = scene.walk_path();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let rays: Vec<(Vector3<f64>, Vector3<f64>)> = (0..307_200)
            .map(|k| {
                let p = path[k % path.len()];
                let d = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-0.5..0.5f64),
                )
                .normalize();
                (Vector3::new(p.x, p.y, 1.4), d)
            })
            .collect();
        let c = cpu_ns();
        let mut s = 0.0;
        for (o, d) in &rays {
            s += scene.cast(o, d, 260.0).map(|h| h.distance + h.albedo).unwrap_or(0.0);
        }
        let dt = (cpu_ns() - c) * 1e-9;
        eprintln!("{:?}: random rays: {:.3} us/ray cpu ({s})", scene.kind(), dt / rays.len() as f64 * 1e6);
        let o = Vector3::new(path[0].x, path[0].y, 1.4);
        let mut s = 0.0;
        let c = cpu_ns();
        for v in 0..480 {
            for u in 0..640 {
                let d = Vector3::new(1.0, -(u as f64 - 320.0) / 400.0, -(v as f64 - 240.0) / 400.0).normalize();
                s += scene.cast(&o, &d, 260.0).map(|h| h.albedo).unwrap_or(0.0);
            }
        }
        let dt = (cpu_ns() - c) * 1e-9;
        eprintln!("  camera bundle: {:.3} us/ray cpu ({s})", dt / 307200.0 * 1e6);
        let model = livox(0.02, 0.02);
        let pose_at = moving_pose(o, 0.0, 0.0);
        let firings = model.firing_pattern(0);
        let c = cpu_ns();
        let mut s = 0.0;
        for f in &firings {
            let pose = pose_at(f.time_offset_s as f64);
            s += scene
                .cast(&pose.translation, &pose.rotation.act(&f.direction), 260.0)
                .map(|h| h.distance)
                .unwrap_or(0.0);
        }
        let dt = (cpu_ns() - c) * 1e-9;
        eprintln!(
            "  livox rays sequential: {:.3} us/ray cpu, {:.1} ms/frame ({s})",
            dt / firings.len() as f64 * 1e6,
            dt * 1e3
        );
        let t = std::time::Instant::now();
        for f in 0..10 {
            let mut rng = ChaCha8Rng::seed_from_u64(f);
            let _ = model.scan(&scene, f, 0.1 * f as f64, &pose_at, &mut rng);
        }
        eprintln!("  livox frame (rayon) {:.2} ms wall", t.elapsed().as_secs_f64() * 100.0);
    }
}

#[test]
fn zz_render_adhoc() {
    let views = [
        ("garage_aisle", garage(), Vector3::new(4.0, 8.0, 1.5), 0.0f64, 0.0f64),
        ("garage_rows", garage(), Vector3::new(14.0, 8.0, 1.5), 1.4, -0.15),
        ("corridor", corridor(), Vector3::new(4.0, 0.0, 1.5), 0.0, 0.0),
        ("corridor_side", corridor(), Vector3::new(14.0, -0.5, 1.5), 1.2, -0.1),
    ];
    for (name, scene, o, yaw, pitch) in views {
        let (w, h) = (640usize, 480usize);
        let mut img = Vec::with_capacity(w * h);
        let f = 400.0;
        let r = SO3::exp(&Vector3::new(0.0, 0.0, yaw)).compose(&SO3::exp(&Vector3::new(0.0, -pitch, 0.0)));
        for v in 0..h {
            for u in 0..w {
                let d = r.act(&Vector3::new(f, -(u as f64 - 320.0), -(v as f64 - 240.0)).normalize());
                let a = scene
                    .cast(&o, &d, 260.0)
                    .map(|hit| hit.albedo * (0.35 + 0.65 * -hit.normal.dot(&d)))
                    .unwrap_or(0.0);
                img.push((a.clamp(0.0, 1.0) * 255.0) as u8);
            }
        }
        let mut out = format!("P5\n{w} {h}\n255\n").into_bytes();
        out.extend(img);
        std::fs::write(format!("/tmp/sim-a-{name}.pgm"), out).unwrap();
    }
}
