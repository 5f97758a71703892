//! Property tests of the trajectory writers and readers: any trajectory written as
//! TUM, KITTI (+ times) or EuRoC reads back as the same trajectory (TUM / KITTI stamps and
//! translations bit for bit, rotations to rounding, EuRoC stamps to the nanosecond), and a
//! written file with one line broken is refused with an error naming that line.

use nalgebra::{Vector3, Vector6};
use proptest::prelude::*;
use rigcal_engine::SE3;
use rigcal_io::trajectory::{
    parse_euroc, parse_kitti, parse_tum, write_euroc, write_kitti, write_kitti_times, write_tum,
};
use rigcal_io::Trajectory;
use std::path::Path;

fn trajectory(t0: std::ops::Range<f64>) -> impl Strategy<Value = Trajectory> {
    let pose = (prop::array::uniform3(-3.2..3.2f64), prop::array::uniform3(-1e4..1e4f64)).prop_map(|(w, t)| {
        SE3::exp(&Vector6::new(w[0], w[1], w[2], 0.0, 0.0, 0.0))
            .compose(&SE3::new(rigcal_engine::SO3::identity(), Vector3::new(t[0], t[1], t[2])))
    });
    (t0, prop::collection::vec((pose, 1e-3..2.0f64), 1..40)).prop_map(|(t0, samples)| {
        let mut t = t0;
        let mut out = Trajectory::default();
        for (p, dt) in samples {
            out.stamps.push(t);
            out.poses.push(p);
            t += dt;
        }
        out
    })
}

fn rotation_error(a: &SE3, b: &SE3) -> f64 {
    a.rotation.inverse().compose(&b.rotation).log().norm()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn tum_round_trip(t in trajectory(-1e9..2e9)) {
        let back = parse_tum(&write_tum(&t), Path::new("x.tum")).unwrap();
        prop_assert_eq!(&back.stamps, &t.stamps);
        for (a, b) in back.poses.iter().zip(&t.poses) {
            prop_assert_eq!(a.translation, b.translation);
            prop_assert!(rotation_error(a, b) < 1e-14);
        }
    }

    #[test]
    fn kitti_round_trip(t in trajectory(0.0..1e5)) {
        let back = parse_kitti(&write_kitti(&t), Path::new("x.txt"), &write_kitti_times(&t), Path::new("times.txt")).unwrap();
        prop_assert_eq!(&back.stamps, &t.stamps);
        for (a, b) in back.poses.iter().zip(&t.poses) {
            prop_assert_eq!(a.translation, b.translation);
            prop_assert!(rotation_error(a, b) < 1e-13);
        }
    }

    #[test]
    fn euroc_round_trip(t in trajectory(1.0e9..2.0e9)) {
        let back = parse_euroc(&write_euroc(&t), Path::new("x.csv")).unwrap();
        prop_assert_eq!(back.len(), t.len());
        for (a, b) in back.stamps.iter().zip(&t.stamps) {
            // Stamps are written in whole nanoseconds; f64 resolves ~0.2 µs at 1.5e9 s.
            prop_assert!((a - b).abs() <= 1e-9f64.max(4.0 * f64::EPSILON * b.abs()), "{a} vs {b}");
        }
        for (a, b) in back.poses.iter().zip(&t.poses) {
            prop_assert_eq!(a.translation, b.translation);
            prop_assert!(rotation_error(a, b) < 1e-14);
        }
    }

    #[test]
    fn a_broken_line_is_named(t in trajectory(0.0..1e3), which in 0usize..40, garbage in "[a-z]{1,5}|nan|inf|") {
        let text = write_tum(&t);
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        // Line 1 is the header comment; data line k is line k + 2 (1-based).
        let k = which % t.len();
        let mut tokens: Vec<String> = lines[k + 1].split(' ').map(String::from).collect();
        tokens[3] = garbage.clone();
        lines[k + 1] = tokens.into_iter().filter(|s| !s.is_empty()).collect::<Vec<_>>().join(" ");
        let err = parse_tum(&lines.join("\n"), Path::new("x.tum")).unwrap_err().to_string();
        prop_assert!(err.starts_with(&format!("x.tum:{}:", k + 2)), "{err}");
    }
}
