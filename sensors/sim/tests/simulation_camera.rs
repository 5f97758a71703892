//! Tests of the camera renderer (`rigcal_sim::camera`) against simple scenes
//! defined here: planes with procedural albedo and a textured box room.
//!
//! `cargo test --profile release-test -p rigcal-sim --test simulation_camera -- --nocapture` prints the
//! measured figures (centroid errors, SNRs, render time). With `RIGCAL_CAMERA_PNG_DIR` set, the
//! render-time test also writes sample PNGs there.

use nalgebra::{Matrix3, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rigcal_engine::{SE3, SO3};
use rigcal_sim::camera::{
    CameraConfig, CameraRenderer, DistortionConfig, DistortionModel, GrayImage, PointLight, RenderedImage,
};
use rigcal_sim::{RayCaster, SimulationError, SurfaceHit};
use std::time::Instant;

// ---------------------------------------------------------------------------------------------
// Test scenes
// ---------------------------------------------------------------------------------------------

type Albedo = Box<dyn Fn(&Vector3<f64>) -> f64 + Send + Sync>;

/// A change to a camera config.
type Edit = Box<dyn Fn(&mut CameraConfig)>;

/// An infinite plane `n·(x − p) = 0` with a procedural albedo.
struct Plane {
    point: Vector3<f64>,
    normal: Vector3<f64>,
    albedo: Albedo,
}

impl Plane {
    fn new(point: Vector3<f64>, normal: Vector3<f64>, albedo: Albedo) -> Self {
        Self { point, normal: normal.normalize(), albedo }
    }
}

impl RayCaster for Plane {
    fn cast(&self, origin: &Vector3<f64>, direction: &Vector3<f64>, max_range: f64) -> Option<SurfaceHit> {
        let denom = self.normal.dot(direction);
        if denom.abs() < 1e-12 {
            return None;
        }
        let s = self.normal.dot(&(self.point - origin)) / denom;
        if !(s > 1e-9 && s <= max_range) {
            return None;
        }
        let point = origin + direction * s;
        let normal = if denom < 0.0 { self.normal } else { -self.normal };
        Some(SurfaceHit { distance: s, point, normal, albedo: (self.albedo)(&point), primitive: 0 })
    }
}

/// The nearest hit over several planes.
struct Planes(Vec<Plane>);

impl RayCaster for Planes {
    fn cast(&self, origin: &Vector3<f64>, direction: &Vector3<f64>, max_range: f64) -> Option<SurfaceHit> {
        let mut best: Option<SurfaceHit> = None;
        for (i, p) in self.0.iter().enumerate() {
            if let Some(mut h) = p.cast(origin, direction, best.map_or(max_range, |b| b.distance)) {
                h.primitive = i;
                best = Some(h);
            }
        }
        best
    }
}

/// A 10 m × 8 m × 3 m room `[-5, 5] × [-4, 4] × [0, 3]` (z up) with checkered, striped walls.
fn box_room() -> Planes {
    let texture = |p: &Vector3<f64>| {
        // Offset by 0.1 m so that no wall lies on a checker boundary (no speckle from rounding).
        let q = p.add_scalar(0.1) / 0.4;
        let c = (q.x.floor() + q.y.floor() + q.z.floor()) as i64;
        let checker = if c.rem_euclid(2) == 0 { 0.75 } else { 0.25 };
        let stripes = 0.1 * ((p.x + p.y + p.z) * 7.0).sin();
        (checker + stripes).clamp(0.0, 1.0)
    };
    let planes = [
        (Vector3::new(5.0, 0.0, 0.0), Vector3::x()),
        (Vector3::new(-5.0, 0.0, 0.0), Vector3::x()),
        (Vector3::new(0.0, 4.0, 0.0), Vector3::y()),
        (Vector3::new(0.0, -4.0, 0.0), Vector3::y()),
        (Vector3::new(0.0, 0.0, 0.0), Vector3::z()),
        (Vector3::new(0.0, 0.0, 3.0), Vector3::z()),
    ];
    Planes(planes.into_iter().map(|(p, n)| Plane::new(p, n, Box::new(texture))).collect())
}

/// `T_world_camera` of an optical camera at `position` looking along world +x (right = −y,
/// down = −z), then rotated by `Exp(rot_camera)` in its own frame.
fn camera_pose(position: Vector3<f64>, rot_camera: Vector3<f64>) -> SE3 {
    let base = Matrix3::<f64>::from_columns(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    let r = base * SO3::exp(&rot_camera).matrix();
    SE3::new(SO3::from_matrix(&r), position)
}

fn config() -> CameraConfig {
    CameraConfig::default()
}

/// Ambient light only, fixed unit gain, no vignetting: DN = albedo · ambient · 8000 · 255/1e4.
fn linear_config() -> CameraConfig {
    let mut c = config();
    c.lighting.ambient = 1.0;
    c.lighting.headlamp.intensity = 0.0;
    c.sensor.auto_exposure = false;
    c.sensor.gain = 1.0;
    c
}

fn render_static(r: &CameraRenderer, scene: &dyn RayCaster, pose: SE3, seed: u64) -> RenderedImage {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    r.render(scene, &move |_| pose, 0.0, &mut rng)
}

/// Mean and standard deviation of the pixels of a `w × h` patch at `(x0, y0)`.
fn patch_stats(img: &GrayImage, x0: u32, y0: u32, w: u32, h: u32) -> (f64, f64) {
    let vals: Vec<f64> = (y0..y0 + h)
        .flat_map(|y| (x0..x0 + w).map(move |x| (x, y)))
        .map(|(x, y)| f64::from(img.get(x, y).unwrap()))
        .collect();
    let n = vals.len() as f64;
    let mean = vals.iter().sum::<f64>() / n;
    let var = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// Intensity centroid and second moments (σ_u, σ_v) of the blob in the window of half-size
/// `half` around `centre`, with the window border's mean as background; `None` if the window
/// leaves the image.
fn blob(img: &GrayImage, centre: Vector2<f64>, half: i64) -> Option<(Vector2<f64>, f64, f64)> {
    let (cu, cv) = (centre.x.round() as i64, centre.y.round() as i64);
    if cu - half < 0 || cv - half < 0 || cu + half >= i64::from(img.width) || cv + half >= i64::from(img.height) {
        return None;
    }
    let px = |u: i64, v: i64| f64::from(img.get(u as u32, v as u32).unwrap());
    let (mut border, mut nb) = (0.0, 0.0);
    for d in -half..=half {
        for (u, v) in [(cu + d, cv - half), (cu + d, cv + half), (cu - half, cv + d), (cu + half, cv + d)] {
            border += px(u, v);
            nb += 1.0;
        }
    }
    let bg = border / nb;
    let (mut sw, mut su, mut sv, mut suu, mut svv) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for v in cv - half..=cv + half {
        for u in cu - half..=cu + half {
            let w = (px(u, v) - bg).max(0.0);
            sw += w;
            su += w * u as f64;
            sv += w * v as f64;
            suu += w * (u as f64).powi(2);
            svv += w * (v as f64).powi(2);
        }
    }
    let (mu, mv) = (su / sw, sv / sw);
    Some((Vector2::new(mu, mv), (suu / sw - mu * mu).sqrt(), (svv / sw - mv * mv).sqrt()))
}

fn config_field(err: SimulationError) -> String {
    match err {
        SimulationError::Config { field, .. } => field,
        other => panic!("expected a config error, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Geometry
// ---------------------------------------------------------------------------------------------

/// Marker grid on the wall `x = 4`: 8 cm white squares every 0.5 m in (y, z) on a dark wall.
const MARKER_SPACING: f64 = 0.5;
const MARKER_HALF: f64 = 0.04;
const WALL_X: f64 = 4.0;

fn marker_wall() -> Plane {
    Plane::new(
        Vector3::new(WALL_X, 0.0, 0.0),
        -Vector3::x(),
        Box::new(|p: &Vector3<f64>| {
            let dy = p.y - (p.y / MARKER_SPACING).round() * MARKER_SPACING;
            let dz = p.z - (p.z / MARKER_SPACING).round() * MARKER_SPACING;
            if dy.abs() <= MARKER_HALF && dz.abs() <= MARKER_HALF {
                1.0
            } else {
                0.05
            }
        }),
    )
}

fn marker_centres() -> Vec<Vector3<f64>> {
    let mut out = Vec::new();
    for iy in -8..=8 {
        for iz in -8..=8 {
            out.push(Vector3::new(WALL_X, f64::from(iy) * MARKER_SPACING, f64::from(iz) * MARKER_SPACING));
        }
    }
    out
}

#[test]
fn marker_centroids_match_the_camera_model_projection() {
    let cases = [
        (
            "radtan",
            458.654,
            457.296,
            DistortionModel::Radtan,
            vec![-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05],
        ),
        ("equidistant", 380.0, 381.0, DistortionModel::Equidistant, vec![-0.013, 0.02, -0.012, 0.003]),
    ];
    let wall = marker_wall();
    let pose = camera_pose(Vector3::new(0.2, -0.1, 0.3), Vector3::new(0.06, -0.09, 0.12));
    let pose_inv = pose.inverse();
    for (name, fx, fy, model, coefficients) in cases {
        let mut c = linear_config();
        c.fx = fx;
        c.fy = fy;
        c.cx = 322.1;
        c.cy = 241.3;
        c.distortion = DistortionConfig { model, coefficients };
        let r = CameraRenderer::new(&c).unwrap();
        let img = render_static(&r, &wall, pose, 3).image;
        let pinhole = rigcal_factors::camera_model::CameraModel::pinhole(fx, fy, c.cx, c.cy).unwrap();
        let (mut n, mut max_err, mut sum_sq, mut max_distortion) = (0usize, 0.0f64, 0.0, 0.0f64);
        for x in marker_centres() {
            let p_cam = pose_inv.act(&x);
            let Ok(uv) = r.model().project_point(&p_cam) else { continue };
            // Skip markers at the rim, where the lens model folds over (not unprojectable).
            if r.model().unproject(&uv).map_or(true, |ray| (ray - p_cam / p_cam.z).amax() > 1e-6) {
                continue;
            }
            let Some((centroid, _, _)) = blob(&img, uv, 12) else { continue };
            let err = (centroid - uv).norm();
            n += 1;
            max_err = max_err.max(err);
            sum_sq += err * err;
            max_distortion = max_distortion.max((pinhole.project_point(&p_cam).unwrap() - uv).norm());
        }
        let rms = (sum_sq / n as f64).sqrt();
        println!(
            "{name}: {n} markers, centroid − π(X): max {max_err:.4} px, rms {rms:.4} px \
             (distortion moves markers up to {max_distortion:.1} px)"
        );
        assert!(n >= 40, "{name}: only {n} markers measured");
        assert!(max_distortion > 5.0, "{name}: distortion is not exercised ({max_distortion} px)");
        assert!(max_err < 0.5, "{name}: marker centroid {max_err} px from the projection");
    }
}

#[test]
fn motion_blur_smears_along_the_motion_around_the_mid_exposure_pose() {
    let wall = marker_wall();
    let mut c = linear_config();
    c.sensor.noise = false;
    c.exposure_time_s = 0.04;
    c.motion_blur_samples = 24;
    let blurred = CameraRenderer::new(&c).unwrap();
    c.motion_blur_samples = 1;
    let sharp = CameraRenderer::new(&c).unwrap();
    // Moving sideways (world −y = camera +x) at 3 m/s: 12 cm ≈ 14 px during the exposure at 4 m.
    let start = Vector3::new(0.0, 0.0, 0.2);
    let pose_at = move |t: f64| camera_pose(start - Vector3::y() * 3.0 * t, Vector3::zeros());
    let stamp = 0.5;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let img_b = blurred.render(&wall, &pose_at, stamp, &mut rng).image;
    let img_s = sharp.render(&wall, &pose_at, stamp, &mut rng).image;
    let mid_inv = pose_at(stamp).inverse();
    let x = Vector3::new(WALL_X, -0.5, 0.0);
    let uv = sharp.model().project_point(&mid_inv.act(&x)).unwrap();
    let (cb, su_b, sv_b) = blob(&img_b, uv, 20).unwrap();
    let (cs, su_s, sv_s) = blob(&img_s, uv, 20).unwrap();
    let blur_px = 3.0 * 0.04 * c.fx / WALL_X;
    println!(
        "motion blur {blur_px:.1} px: σ_u {su_s:.2} → {su_b:.2} px, σ_v {sv_s:.2} → {sv_b:.2} px, \
         centroid offsets {:.3} / {:.3} px",
        (cs - uv).norm(),
        (cb - uv).norm()
    );
    assert!((cb - uv).norm() < 0.5 && (cs - uv).norm() < 0.5);
    // A box of width w convolved with a box of width b: σ² = (w² + b²) / 12.
    let expected_su = (su_s.powi(2) + blur_px.powi(2) / 12.0).sqrt();
    assert!((su_b - expected_su).abs() < 0.15 * expected_su, "σ_u {su_b} vs {expected_su}");
    assert!((sv_b - sv_s).abs() < 0.1 * sv_s, "σ_v {sv_b} vs {sv_s}");
}

// ---------------------------------------------------------------------------------------------
// Radiometry
// ---------------------------------------------------------------------------------------------

fn uniform_plane(albedo: f64, distance: f64) -> Plane {
    Plane::new(Vector3::new(distance, 0.0, 0.0), Vector3::x(), Box::new(move |_| albedo))
}

#[test]
fn uniform_plane_renders_uniformly_and_scales_with_albedo() {
    let c = linear_config();
    let r = CameraRenderer::new(&c).unwrap();
    let pose = camera_pose(Vector3::zeros(), Vector3::zeros());
    let g0 = 255.0 / c.sensor.full_well_electrons;
    let epu = c.sensor.electrons_per_unit_radiance;
    let mut means = Vec::new();
    for albedo in [0.3, 0.6] {
        let img = render_static(&r, &uniform_plane(albedo, 3.0), pose, 5).image;
        let expected = albedo * c.lighting.ambient * epu * g0;
        let mu_e = expected / g0;
        let read_e = c.sensor.read_noise_dn / g0;
        let expected_std = ((mu_e + read_e * read_e) * g0 * g0 + 1.0 / 12.0).sqrt();
        let (mean, std) = patch_stats(&img, 0, 0, 640, 480);
        let quads: Vec<f64> = [(0, 0), (320, 0), (0, 240), (320, 240)]
            .iter()
            .map(|&(x, y)| patch_stats(&img, x, y, 320, 240).0)
            .collect();
        println!(
            "albedo {albedo}: mean {mean:.3} DN (model {expected:.3}), std {std:.3} DN (model {expected_std:.3}), \
             quadrant means {quads:.3?}"
        );
        assert!((mean - expected).abs() < 0.3, "mean {mean} vs {expected}");
        assert!((std - expected_std).abs() < 0.05 * expected_std, "std {std} vs {expected_std}");
        for q in quads {
            assert!((q - mean).abs() < 0.1, "quadrant {q} vs {mean}");
        }
        means.push(mean);
    }
    let ratio = means[1] / means[0];
    println!("doubling the albedo: signal × {ratio:.4}");
    assert!((ratio - 2.0).abs() < 0.01);
}

#[test]
fn headlamp_and_vignetting_follow_the_light_model() {
    // Headlamp only, on a plane 2 m ahead: E = I cos^(3 + beam_exponent) φ / d², φ the angle
    // of the pixel's ray off the axis.
    let d = 2.0;
    let plane = uniform_plane(1.0, d);
    let pose = camera_pose(Vector3::zeros(), Vector3::zeros());
    let mut c = linear_config();
    c.sensor.noise = false;
    c.lighting.ambient = 0.0;
    c.lighting.headlamp.intensity = 4.0;
    let g0 = 255.0 / c.sensor.full_well_electrons;
    let k = c.sensor.electrons_per_unit_radiance * g0;
    for beam_exponent in [0.0, 2.0] {
        c.lighting.headlamp.beam_exponent = beam_exponent;
        // Illumination scales the environment, not the rig's own lamp.
        for illumination in [1.0, 0.1] {
            c.illumination = illumination;
            let r = CameraRenderer::new(&c).unwrap();
            let img = render_static(&r, &plane, pose, 0).image;
            for (u, v) in [(320u32, 240u32), (600, 240), (320, 20), (20, 460), (600, 400)] {
                let ray = r.model().unproject(&Vector2::new(f64::from(u), f64::from(v))).unwrap();
                let cos = 1.0 / ray.norm();
                let expected = 4.0 * cos.powf(3.0 + beam_exponent) / (d * d) * k;
                let got = f64::from(img.get(u, v).unwrap());
                assert!((got - expected).abs() <= 0.6, "beam {beam_exponent} ({u},{v}): {got} vs {expected:.2}");
            }
        }
    }
    // Full cos⁴ vignetting under ambient light.
    let mut c = linear_config();
    c.sensor.noise = false;
    c.vignetting = 1.0;
    let r = CameraRenderer::new(&c).unwrap();
    let img = render_static(&r, &plane, pose, 0).image;
    for (u, v) in [(320u32, 240u32), (0, 0), (639, 240), (100, 400)] {
        let ray = r.model().unproject(&Vector2::new(f64::from(u), f64::from(v))).unwrap();
        let expected = (1.0 / ray.norm()).powi(4) * k;
        let got = f64::from(img.get(u, v).unwrap());
        assert!((got - expected).abs() <= 0.6, "vignetting ({u},{v}): {got} vs {expected:.2}");
    }
}

#[test]
fn point_lights_shade_and_cast_shadows() {
    // Floor z = 0 lit by a ceiling lamp at (3, 0, 2.5).
    let floor = Plane::new(Vector3::zeros(), Vector3::z(), Box::new(|_| 0.5));
    let lamp = Vector3::new(3.0, 0.0, 2.5);
    let mut c = linear_config();
    c.sensor.noise = false;
    c.lighting.ambient = 0.0;
    c.lighting.point_lights = vec![PointLight { position_m: lamp.into(), intensity: 6.0 }];
    // Camera 1.5 m up looking down 45° toward +x.
    let pose = camera_pose(Vector3::new(0.0, 0.0, 1.5), Vector3::new(-std::f64::consts::FRAC_PI_4, 0.0, 0.0));
    let r = CameraRenderer::new(&c).unwrap();
    let img = render_static(&r, &floor, pose, 0).image;
    let g0 = 255.0 / c.sensor.full_well_electrons;
    let k = c.sensor.electrons_per_unit_radiance * g0;
    let (u, v) = (320u32, 240u32);
    let ray_c = r.model().unproject(&Vector2::new(f64::from(u), f64::from(v))).unwrap().normalize();
    let ray_w = pose.rotation.matrix() * ray_c;
    let s = -pose.translation.z / ray_w.z;
    let p = pose.translation + ray_w * s;
    let to = lamp - p;
    let expected = 0.5 * 6.0 * (to.z / to.norm()) / to.norm_squared() * k;
    let got = f64::from(img.get(u, v).unwrap());
    println!("point light on the floor at {p:.2?}: {got} DN (model {expected:.2})");
    assert!((got - expected).abs() <= 0.6);

    // A wall x = 2 between the lamp (x = 3) and the floor near the camera: shadowed, except the
    // wall itself, which faces the lamp only from the far side.
    let wall_and_floor = Planes(vec![
        Plane::new(Vector3::zeros(), Vector3::z(), Box::new(|_| 0.5)),
        Plane::new(Vector3::new(2.0, 0.0, 0.0), Vector3::x(), Box::new(|_| 0.5)),
    ]);
    let img = render_static(&r, &wall_and_floor, pose, 0).image;
    // The bottom rows see the floor at x < 2: in shadow (0 DN, no ambient light).
    assert_eq!(img.get(320, 470), Some(0));
    c.lighting.shadows = false;
    let r = CameraRenderer::new(&c).unwrap();
    let img = render_static(&r, &wall_and_floor, pose, 0).image;
    assert!(img.get(320, 470).unwrap() > 5);
}

// ---------------------------------------------------------------------------------------------
// Low light
// ---------------------------------------------------------------------------------------------

#[test]
fn low_light_lowers_the_snr_under_auto_gain() {
    let plane = uniform_plane(0.5, 3.0);
    let pose = camera_pose(Vector3::zeros(), Vector3::new(0.05, 0.1, 0.0));
    let mut results = Vec::new();
    for illumination in [1.0, 0.1, 0.05, 0.01] {
        let mut c = config();
        c.illumination = illumination;
        let r = CameraRenderer::new(&c).unwrap();
        let frame = render_static(&r, &plane, pose, 9);
        let (mean, std) = patch_stats(&frame.image, 300, 220, 40, 40);
        println!(
            "illumination {illumination}: gain {:.2}, exposure ×{:.3}, mean {mean:.1} DN, std {std:.2} DN, SNR {:.1}",
            frame.gain,
            frame.exposure_scale,
            mean / std
        );
        results.push((frame.gain, mean, mean / std));
    }
    let (g1, m1, snr1) = results[0];
    let (g01, m01, snr01) = results[1];
    assert!(g1 < 1.1 && g01 > 8.0, "gains {g1} {g01}");
    // Auto gain keeps the brightness ...
    assert!((m01 - m1).abs() < 0.1 * m1, "means {m1} {m01}");
    // ... but the SNR drops (√10 ≈ 3.2 if shot-noise limited, more with read noise).
    assert!(snr01 < snr1 / 3.0, "SNR {snr1} → {snr01}");
    // At the gain cap, images get darker too.
    let (g001, m001, snr001) = results[3];
    assert_eq!(g001, 16.0);
    assert!(m001 < 0.3 * m1 && snr001 < snr01);
}

#[test]
fn extreme_settings_stay_in_range_without_panics() {
    let room = box_room();
    let pose = camera_pose(Vector3::new(0.0, 0.0, 1.5), Vector3::new(0.1, 0.2, 0.3));
    let variants: Vec<Edit> = vec![
        Box::new(|c| c.illumination = 0.0),
        Box::new(|c| c.illumination = 1e9),
        Box::new(|c| {
            c.illumination = 1e300;
            c.lighting.ambient = 1e300;
        }),
        Box::new(|c| {
            c.illumination = 1e9;
            c.sensor.auto_exposure = false;
        }),
        Box::new(|c| {
            c.sensor.read_noise_dn = 1e6;
            c.sensor.max_gain = 1e6;
            c.illumination = 1e-6;
        }),
        Box::new(|c| {
            c.sensor.full_well_electrons = 1.0;
            c.sensor.electrons_per_unit_radiance = 1e12;
        }),
        Box::new(|c| {
            c.lighting.headlamp.intensity = 1e12;
            c.lighting.headlamp.beam_exponent = 1e3;
            c.max_range_m = 1e-3;
            c.background_radiance = 1e10;
        }),
    ];
    for (i, v) in variants.iter().enumerate() {
        let mut c = config();
        c.width = 160;
        c.height = 120;
        c.fx = 115.0;
        c.fy = 115.0;
        c.cx = 79.5;
        c.cy = 59.5;
        v(&mut c);
        let r = CameraRenderer::new(&c).unwrap();
        let f = render_static(&r, &room, pose, 2);
        assert_eq!(f.image.data.len(), 160 * 120);
        let mean = f.image.data.iter().map(|&x| f64::from(x)).sum::<f64>() / f.image.data.len() as f64;
        println!("extreme variant {i}: mean {mean:.1} DN, gain {:.3e}, exposure ×{:.3e}", f.gain, f.exposure_scale);
        assert!(f.gain.is_finite() && f.exposure_scale.is_finite());
        if i == 2 || i == 3 {
            assert!(mean > 250.0, "variant {i} should saturate");
        }
        if i == 1 {
            assert!((mean - 100.0).abs() < 15.0, "auto exposure should darken a bright scene: {mean}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Determinism
// ---------------------------------------------------------------------------------------------

#[test]
fn same_seed_same_bytes_different_seed_different_noise() {
    let room = box_room();
    let mut c = config();
    c.illumination = 0.2;
    c.motion_blur_samples = 3;
    let r = CameraRenderer::new(&c).unwrap();
    let pose_at = |t: f64| camera_pose(Vector3::new(0.5 * t, 0.1, 1.4), Vector3::new(0.0, 0.3 * t, 0.1));
    let render = |seed: u64| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        r.render(&room, &pose_at, 0.7, &mut rng)
    };
    let a = render(42);
    let b = render(42);
    let other = render(43);
    assert_eq!(a, b);
    let differing = a.image.data.iter().zip(&other.image.data).filter(|(x, y)| x != y).count();
    println!("different seeds: {differing} of {} pixels differ", a.image.data.len());
    assert!(differing > a.image.data.len() / 2);
    // Independent of the thread count.
    let single = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| render(42));
    assert_eq!(a, single);
    // Consecutive frames from one RNG get different noise.
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let f1 = r.render(&room, &pose_at, 0.7, &mut rng);
    let f2 = r.render(&room, &pose_at, 0.7, &mut rng);
    assert_eq!(f1, a);
    assert_ne!(f1.image, f2.image);
}

// ---------------------------------------------------------------------------------------------
// Configuration
// ---------------------------------------------------------------------------------------------

#[test]
fn bad_settings_name_their_field() {
    let cases: Vec<(&str, Edit)> = vec![
        ("camera.width", Box::new(|c| c.width = 0)),
        ("camera.height", Box::new(|c| c.height = 100_000)),
        ("camera.fx", Box::new(|c| c.fx = 0.0)),
        ("camera.fx", Box::new(|c| c.fx = -400.0)),
        ("camera.fy", Box::new(|c| c.fy = f64::NAN)),
        ("camera.cx", Box::new(|c| c.cx = f64::INFINITY)),
        ("camera.illumination", Box::new(|c| c.illumination = -0.1)),
        ("camera.rate_hz", Box::new(|c| c.rate_hz = 0.0)),
        ("camera.exposure_time_s", Box::new(|c| c.exposure_time_s = 0.2)),
        ("camera.motion_blur_samples", Box::new(|c| c.motion_blur_samples = 0)),
        ("camera.supersampling", Box::new(|c| c.supersampling = 5)),
        ("camera.vignetting", Box::new(|c| c.vignetting = 1.5)),
        ("camera.max_range_m", Box::new(|c| c.max_range_m = 0.0)),
        ("camera.lighting.ambient", Box::new(|c| c.lighting.ambient = -1.0)),
        (
            "camera.lighting.point_lights[1].position_m",
            Box::new(|c| {
                c.lighting.point_lights = vec![
                    PointLight { position_m: [0.0, 0.0, 3.0], intensity: 1.0 },
                    PointLight { position_m: [f64::NAN, 0.0, 3.0], intensity: 1.0 },
                ]
            }),
        ),
        ("camera.sensor.read_noise_dn", Box::new(|c| c.sensor.read_noise_dn = -1.0)),
        ("camera.sensor.full_well_electrons", Box::new(|c| c.sensor.full_well_electrons = 0.0)),
        ("camera.sensor.max_gain", Box::new(|c| c.sensor.max_gain = 0.5)),
        ("camera.sensor.target_mean_dn", Box::new(|c| c.sensor.target_mean_dn = 300.0)),
        (
            "camera.distortion.coefficients",
            Box::new(|c| {
                c.distortion = DistortionConfig { model: DistortionModel::Radtan, coefficients: vec![0.1; 3] }
            }),
        ),
        (
            "camera.distortion.coefficients",
            Box::new(|c| {
                c.distortion = DistortionConfig { model: DistortionModel::Equidistant, coefficients: vec![0.1; 5] }
            }),
        ),
        (
            "camera.distortion.coefficients",
            Box::new(|c| c.distortion = DistortionConfig { model: DistortionModel::None, coefficients: vec![0.1] }),
        ),
        (
            "camera.distortion.coefficients",
            Box::new(|c| {
                c.distortion =
                    DistortionConfig { model: DistortionModel::Radtan, coefficients: vec![0.1, f64::NAN, 0.0, 0.0] }
            }),
        ),
    ];
    for (field, edit) in cases {
        let mut c = config();
        edit(&mut c);
        let err = CameraRenderer::new(&c).unwrap_err();
        let msg = err.to_string();
        assert_eq!(config_field(err), field, "{msg}");
    }
    // Valid distortion parameter counts.
    for (model, n) in [(DistortionModel::Radtan, 4), (DistortionModel::Radtan, 5), (DistortionModel::Equidistant, 4)] {
        let mut c = config();
        c.distortion = DistortionConfig { model, coefficients: vec![0.01; n] };
        assert!(CameraRenderer::new(&c).is_ok());
    }
}

#[test]
fn config_serde_defaults_and_unknown_fields() {
    let c: CameraConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(c, CameraConfig::default());
    assert!(c.validate().is_ok());
    let json = r#"{
        "width": 752, "height": 480, "fx": 458.654, "fy": 457.296, "cx": 367.215, "cy": 248.375,
        "distortion": {"model": "radtan", "coefficients": [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]},
        "rate_hz": 20, "illumination": 0.1,
        "lighting": {"ambient": 0.5, "headlamp": {"intensity": 3}, "point_lights": [{"position_m": [1, 2, 3], "intensity": 4}]},
        "sensor": {"read_noise_dn": 0.8, "max_gain": 8}
    }"#;
    let c: CameraConfig = serde_json::from_str(json).unwrap();
    assert_eq!(c.width, 752);
    assert_eq!(c.distortion.model, DistortionModel::Radtan);
    assert_eq!(c.lighting.headlamp.intensity, 3.0);
    assert_eq!(c.lighting.headlamp.beam_exponent, 2.0);
    assert_eq!(c.sensor.max_gain, 8.0);
    assert_eq!(c.sensor.full_well_electrons, 10_000.0);
    assert!(CameraRenderer::new(&c).is_ok());
    let back: CameraConfig = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
    assert_eq!(back, c);
    for bad in
        [r#"{"widht": 640}"#, r#"{"sensor": {"noize": true}}"#, r#"{"distortion": {"model": "radtan", "k1": 0.1}}"#]
    {
        assert!(serde_json::from_str::<CameraConfig>(bad).is_err(), "{bad}");
    }
    let aliased: CameraConfig =
        serde_json::from_str(r#"{"distortion": {"model": "fisheye", "coefficients": [0, 0, 0, 0]}}"#).unwrap();
    assert_eq!(aliased.distortion.model, DistortionModel::Equidistant);
}

#[test]
fn camera_info_carries_the_intrinsics() {
    let mut c = config();
    c.distortion =
        DistortionConfig { model: DistortionModel::Radtan, coefficients: vec![-0.28, 0.07, 0.0002, 0.00002] };
    let r = CameraRenderer::new(&c).unwrap();
    let info = r.camera_info(12.5, "camera_optical");
    assert_eq!((info.width, info.height), (640, 480));
    assert_eq!(info.header.frame_id, "camera_optical");
    assert!((info.stamp() - 12.5).abs() < 1e-9);
    assert_eq!(info.distortion_model, "plumb_bob");
    assert_eq!(info.d, vec![-0.28, 0.07, 0.0002, 0.00002, 0.0]);
    assert_eq!(info.k, [460.0, 0.0, 319.5, 0.0, 460.0, 239.5, 0.0, 0.0, 1.0]);
    assert_eq!(info.p, [460.0, 0.0, 319.5, 0.0, 0.0, 460.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]);
    c.distortion = DistortionConfig { model: DistortionModel::Equidistant, coefficients: vec![0.1, 0.2, 0.3, 0.4] };
    let info = CameraRenderer::new(&c).unwrap().camera_info(0.0, "cam");
    assert_eq!(info.distortion_model, "equidistant");
    assert_eq!(info.d, vec![0.1, 0.2, 0.3, 0.4]);
}

// ---------------------------------------------------------------------------------------------
// Encoding and speed
// ---------------------------------------------------------------------------------------------

#[test]
fn png_and_jpeg_round_trip() {
    let room = box_room();
    let mut c = config();
    c.width = 320;
    c.height = 240;
    c.fx = 230.0;
    c.fy = 230.0;
    c.cx = 159.5;
    c.cy = 119.5;
    let r = CameraRenderer::new(&c).unwrap();
    let frame = render_static(&r, &room, camera_pose(Vector3::new(-1.0, 0.5, 1.5), Vector3::new(0.1, 0.4, 0.0)), 8);
    let png = frame.image.to_png().unwrap();
    let decoded = image::load_from_memory(&png).unwrap().to_luma8();
    assert_eq!((decoded.width(), decoded.height()), (320, 240));
    assert_eq!(decoded.as_raw(), &frame.image.data);
    let jpeg = frame.image.to_jpeg(90).unwrap();
    assert_eq!(&jpeg[..2], &[0xFF, 0xD8]);
    let decoded = image::load_from_memory(&jpeg).unwrap().to_luma8();
    let mean_abs = decoded.as_raw().iter().zip(&frame.image.data).map(|(a, b)| f64::from(a.abs_diff(*b))).sum::<f64>()
        / frame.image.data.len() as f64;
    println!("PNG {} bytes, JPEG(90) {} bytes, JPEG mean |error| {mean_abs:.2} DN", png.len(), jpeg.len());
    assert!(mean_abs < 4.0);
    assert!(matches!(frame.image.to_jpeg(0), Err(SimulationError::Config { .. })));
    let msg = frame.image.to_ros_image(rigcal_io::bag::Header::new(1.0, "cam"));
    assert_eq!((msg.encoding.as_str(), msg.step, msg.data.len()), ("mono8", 320, 320 * 240));
}

/// User + system CPU time of this process (Linux `/proc/self/stat`, 100 ticks per second).
fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

#[test]
fn render_time_of_a_vga_frame() {
    let room = box_room();
    let pose = camera_pose(Vector3::new(-2.0, 1.0, 1.5), Vector3::new(0.1, 0.5, 0.05));
    let mut c = config();
    c.distortion =
        DistortionConfig { model: DistortionModel::Radtan, coefficients: vec![-0.28, 0.07, 0.0002, 0.00002] };
    let t0 = Instant::now();
    let r = CameraRenderer::new(&c).unwrap();
    let setup = t0.elapsed();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let pose_at = move |_: f64| pose;
    r.render(&room, &pose_at, 0.0, &mut rng); // warm-up (thread pool)
    let n = 10;
    let (t0, cpu0) = (Instant::now(), process_cpu_s());
    let mut frames = Vec::new();
    for _ in 0..n {
        frames.push(r.render(&room, &pose_at, 0.0, &mut rng));
    }
    let per_frame = t0.elapsed() / n;
    let cpu = process_cpu_s().zip(cpu0).map(|(a, b)| format!("{:.0} ms", (a - b) / f64::from(n) * 1e3));
    println!(
        "640×480, 2×2 supersampling, 6-plane room: setup {setup:.2?}, render {per_frame:.2?} per frame \
         wall, {} CPU ({} threads)",
        cpu.unwrap_or_else(|| "?".into()),
        rayon::current_num_threads()
    );
    // The renderer's own cost: one constant plane filling the view.
    let plane = uniform_plane(0.5, 3.0);
    let flat = move |_: f64| camera_pose(Vector3::zeros(), Vector3::zeros());
    let cpu0 = process_cpu_s();
    for _ in 0..n {
        r.render(&plane, &flat, 0.0, &mut rng);
    }
    let cpu = process_cpu_s().zip(cpu0).map(|(a, b)| format!("{:.0} ms", (a - b) / f64::from(n) * 1e3));
    println!("640×480, 2×2 supersampling, one plane: {} CPU per frame", cpu.unwrap_or_else(|| "?".into()));
    if let Ok(dir) = std::env::var("RIGCAL_CAMERA_PNG_DIR") {
        let dir = std::path::PathBuf::from(dir);
        std::fs::write(dir.join("room_normal.png"), frames[0].image.to_png().unwrap()).unwrap();
        for (name, illumination) in [("room_dim_0.1.png", 0.1), ("room_dark_0.02.png", 0.02)] {
            c.illumination = illumination;
            let f = CameraRenderer::new(&c).unwrap().render(&room, &pose_at, 0.0, &mut rng);
            std::fs::write(dir.join(name), f.image.to_png().unwrap()).unwrap();
        }
        c.illumination = 0.3;
        c.lighting.ambient = 0.2;
        c.lighting.point_lights = vec![
            PointLight { position_m: [2.0, 0.0, 2.9], intensity: 4.0 },
            PointLight { position_m: [-2.0, 2.0, 2.9], intensity: 4.0 },
        ];
        c.lighting.headlamp.intensity = 1.5;
        let f = CameraRenderer::new(&c).unwrap().render(&room, &pose_at, 0.0, &mut rng);
        std::fs::write(dir.join("room_lamps.png"), f.image.to_png().unwrap()).unwrap();
        c.motion_blur_samples = 16;
        c.exposure_time_s = 0.03;
        let moving =
            move |t: f64| camera_pose(Vector3::new(-2.0, 1.0 - 2.0 * t, 1.5), Vector3::new(0.1, 0.5 + t, 0.05));
        let f = CameraRenderer::new(&c).unwrap().render(&room, &moving, 0.0, &mut rng);
        std::fs::write(dir.join("room_blur.png"), f.image.to_png().unwrap()).unwrap();
    }
}
