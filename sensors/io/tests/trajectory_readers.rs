//! Trajectory readers on the real evo test files, round trips through the writers, and
//! corrupted variants (generated here from the real files) that must all fail with a located
//! error and never panic.

// Expected values are copied digit for digit from the files they are read from.
#![allow(clippy::excessive_precision)]

use std::path::{Path, PathBuf};

use approx::assert_relative_eq;
use rigcal_engine::lie::SE3;
use rigcal_io::trajectory::{
    detect, parse_csv, parse_csv_with, parse_euroc, parse_kitti, parse_kitti_with_period, parse_tum, parse_tum_with,
    read_euroc, read_kitti, read_kitti_with, read_trajectory, read_trajectory_with, read_tum, write_euroc, write_kitti,
    write_kitti_times, write_tum, CsvOptions, DuplicateStamps, ReadOptions, TimeUnit, TrajectoryFormat,
};
use rigcal_io::{ReadError, Trajectory};

/// The shared data folder: `<repo>/../shared/data` (same layout on CI).
fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel)
}

fn keep_first() -> ReadOptions {
    ReadOptions { duplicate_stamps: DuplicateStamps::KeepFirst, ..Default::default() }
}

fn evo(name: &str) -> PathBuf {
    data(&format!("trajectories/evo/{name}"))
}

fn text(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap()
}

/// The error message, asserting that it is an error.
fn err<T: std::fmt::Debug>(r: Result<T, ReadError>) -> String {
    match r {
        Ok(v) => panic!("expected an error, got {v:?}"),
        Err(e) => e.to_string(),
    }
}

fn assert_contains(message: &str, parts: &[&str]) {
    for p in parts {
        assert!(message.contains(p), "error {message:?} should contain {p:?}");
    }
}

/// Angle (rad) of `a⁻¹ b`.
fn rotation_gap(a: &SE3, b: &SE3) -> f64 {
    a.rotation.inverse().compose(&b.rotation).log().norm()
}

fn assert_same(a: &Trajectory, b: &Trajectory, stamp_tol: f64, tol: f64) {
    assert_eq!(a.len(), b.len());
    for (k, ((ta, pa), (tb, pb))) in a.stamps.iter().zip(&a.poses).zip(b.stamps.iter().zip(&b.poses)).enumerate() {
        assert!((ta - tb).abs() <= stamp_tol, "stamp {k}: {ta} vs {tb}");
        assert!((pa.translation - pb.translation).amax() <= tol, "translation {k}");
        assert!(rotation_gap(pa, pb) <= tol, "rotation {k}");
    }
}

// ---------------------------------------------------------------- real files

#[test]
fn kitti_ground_truth_with_times() {
    let t = read_kitti(&evo("KITTI_00_gt.txt"), None).unwrap();
    assert_eq!(t.len(), 4541);
    let (t0, t1) = t.time_range().unwrap();
    assert_eq!(t0, 0.0);
    assert_relative_eq!(t1, 470.5816, epsilon = 1e-9);
    assert_relative_eq!(t.stamps[1], 0.1037359, epsilon = 1e-12);
    assert!(rotation_gap(&t.poses[0], &SE3::identity()) < 1e-6);
    assert!(t.poses[0].translation.norm() < 1e-12);
    // last line: … -5.583931e+00 … -3.562758e+00 … 9.696153e+01
    let last = t.poses.last().unwrap().translation;
    assert_relative_eq!(last.x, -5.583931, epsilon = 1e-12);
    assert_relative_eq!(last.y, -3.562758, epsilon = 1e-12);
    assert_relative_eq!(last.z, 96.96153, epsilon = 1e-12);
    t.validate(Path::new("gt")).unwrap();
    assert_eq!(read_trajectory(&evo("KITTI_00_gt.txt"), None).unwrap(), t);
}

#[test]
fn kitti_estimates_need_the_times_file() {
    // ORB and S-PTAM estimates are KITTI format (12 columns), without their own times file.
    for name in ["KITTI_00_ORB.txt", "KITTI_00_SPTAM.txt"] {
        let path = evo(name);
        assert_eq!(detect(&path, &text(&path)).unwrap(), TrajectoryFormat::Kitti);
        let e = err(read_kitti(&path, None));
        assert_contains(&e, &[name, "times file", "_times.txt"]);
        let t = read_kitti(&path, Some(&evo("KITTI_00_gt_times.txt"))).unwrap();
        assert_eq!(t.len(), 4541);
        // With a period instead.
        let options = ReadOptions { kitti_period: Some(0.1), ..Default::default() };
        let p = read_kitti_with(&path, None, &options).unwrap();
        assert_eq!(p.len(), 4541);
        assert_relative_eq!(p.stamps[4540], 454.0, epsilon = 1e-9);
    }
    let orb = read_kitti(&evo("KITTI_00_ORB.txt"), Some(&evo("KITTI_00_gt_times.txt"))).unwrap();
    // line 2: 0.999991417 -0.002448883 -0.003344714 -0.003019783 … -0.005097120 … 0.666445315
    let p = orb.poses[1].translation;
    assert_eq!((p.x, p.y, p.z), (-0.003019783, -0.005097120, 0.666445315));
    let r = orb.poses[1].rotation.matrix();
    assert_relative_eq!(r[(0, 0)], 0.999991417, epsilon = 1e-7);
    assert_relative_eq!(r[(0, 1)], -0.002448883, epsilon = 1e-7);
}

#[test]
fn euroc_ground_truth() {
    let path = evo("V102_groundtruth.csv");
    assert_eq!(detect(&path, &text(&path)).unwrap(), TrajectoryFormat::Euroc);
    let t = read_euroc(&path).unwrap();
    assert_eq!(t.len(), 16702);
    let (t0, t1) = t.time_range().unwrap();
    assert_eq!(t0, 1403715524.0 + 0.907143168);
    assert_eq!(t1, 1403715608.0 + 0.412143104);
    // 1403715524907143168,0.515356,1.996773,0.971104,0.161996,0.789985,-0.205376,0.554528,…
    let p = &t.poses[0];
    assert_eq!((p.translation.x, p.translation.y, p.translation.z), (0.515356, 1.996773, 0.971104));
    let q = p.rotation.quaternion();
    let n = (0.161996f64.powi(2) + 0.789985f64.powi(2) + 0.205376f64.powi(2) + 0.554528f64.powi(2)).sqrt();
    assert_relative_eq!(q.w, 0.161996 / n, epsilon = 1e-12);
    assert_relative_eq!(q.i, 0.789985 / n, epsilon = 1e-12);
    assert_relative_eq!(q.j, -0.205376 / n, epsilon = 1e-12);
    assert_relative_eq!(q.k, 0.554528 / n, epsilon = 1e-12);
    t.validate(&path).unwrap();
}

#[test]
fn tum_files() {
    // (file, poses, first stamp, first tx, last stamp)
    let cases: [(&str, usize, f64, f64, f64); 8] = [
        ("freiburg1_xyz-groundtruth.txt", 3000, 1305031098.6659, 1.3563, 1305031128.7555),
        ("freiburg1_xyz-rgbdslam.txt", 788, 1305031102.160407, 1.344379, 1305031128.722976),
        ("freiburg1_xyz-rgbdslam_drift.txt", 788, 1305031102.160407, 1.344379, 1305031128.722976),
        ("freiburg1_xyz-rgbdslam_drift_short.txt", 40, 1305031102.160407, 1.344379, 1305031103.562651),
        ("freiburg1_xyz-ORB_kf_mono.txt", 32, 1305031110.043299, 0.0, 1305031128.679282),
        ("fr2_desk_ORB.txt", 2893, 1311868164.363181, 0.0, 1311868263.185529),
        ("fr2_desk_ORB_kf_mono.txt", 157, 1311868171.131477, -0.0000143, 1311868262.150528),
        ("georeferenced.tum", 1000, 1.706282470098386526e9, 4.580746042933629942e5, f64::NAN),
    ];
    for (name, count, first, tx, last) in cases {
        let path = evo(name);
        assert_eq!(detect(&path, &text(&path)).unwrap(), TrajectoryFormat::Tum, "{name}");
        let t = read_trajectory(&path, None).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(t.len(), count, "{name}");
        assert_eq!(t.stamps[0], first, "{name}");
        assert_eq!(t.poses[0].translation.x, tx, "{name}");
        if !last.is_nan() {
            assert_eq!(*t.stamps.last().unwrap(), last, "{name}");
        }
        t.validate(&path).unwrap();
        assert_eq!(read_tum(&path).unwrap(), t);
    }
    // V102.txt (an estimate) repeats stamps on lines 432/433, 683/684, 735/736, 787/788.
    let path = evo("V102.txt");
    assert_eq!(detect(&path, &text(&path)).unwrap(), TrajectoryFormat::Tum);
    assert_contains(&err(read_tum(&path)), &["V102.txt:433:", "repeats the stamp of line 432"]);
    let t = read_trajectory_with(&path, None, &keep_first()).unwrap();
    assert_eq!(t.len(), 803);
    assert_eq!(t.stamps[0], 1.403715529112143517e9);
    assert_eq!(t.poses[0].translation.x, -6.151e-2);
    assert_eq!(*t.stamps.last().unwrap(), 1.403715609312143564e9);
    t.validate(&path).unwrap();

    let geo = read_tum(&evo("georeferenced.tum")).unwrap();
    assert_eq!(geo.poses[0].translation.y, 5.429380172093272209e6);
}

#[test]
fn fr2_desk_ground_truth_repeats_a_stamp() {
    // The published file repeats 1311868229.5760 on lines 10862 and 10863.
    let path = evo("fr2_desk_groundtruth.txt");
    assert_eq!(detect(&path, &text(&path)).unwrap(), TrajectoryFormat::Tum);
    let e = err(read_trajectory(&path, None));
    assert_contains(&e, &["fr2_desk_groundtruth.txt:10863:", "1311868229.576", "line 10862", "strictly increasing"]);
    let t = read_trajectory_with(&path, None, &keep_first()).unwrap();
    assert_eq!(t.len(), 20956);
    assert_eq!(t.stamps[0], 1311868163.8697);
    assert_eq!(t.poses[0].translation.x, -0.1357);
    assert_eq!(*t.stamps.last().unwrap(), 1311868263.2342);
    // the first of the two poses was kept
    let k = t.stamps.iter().position(|&s| s == 1311868229.5760).unwrap();
    assert_eq!(t.poses[k].translation.x, 1.4054);
}

#[test]
fn format_names() {
    for (s, f) in [
        ("tum", TrajectoryFormat::Tum),
        ("KITTI", TrajectoryFormat::Kitti),
        ("euroc", TrajectoryFormat::Euroc),
        ("csv", TrajectoryFormat::Csv),
    ] {
        assert_eq!(s.parse::<TrajectoryFormat>().unwrap(), f);
        assert_eq!(f.to_string().parse::<TrajectoryFormat>().unwrap(), f);
    }
    assert!("g2o".parse::<TrajectoryFormat>().unwrap_err().contains("expected tum, kitti, euroc or csv"));
    let p = Path::new("x.txt");
    assert_eq!(detect(p, "t,x,y,z,qx,qy,qz,qw\n1,2,3,4,0,0,0,1\n").unwrap(), TrajectoryFormat::Csv);
    assert_eq!(detect(p, "1,2,3,4,1,0,0,0\n").unwrap(), TrajectoryFormat::Euroc);
    assert_eq!(detect(Path::new("a.tum"), "").unwrap(), TrajectoryFormat::Tum);
    assert_eq!(detect(Path::new("a.csv"), "").unwrap(), TrajectoryFormat::Csv);
    assert_contains(&err(detect(p, "1 2 3\n")), &["x.txt", "cannot tell the trajectory format", "line 1"]);
    assert_contains(&err(detect(p, "")), &["no data line"]);
}

// ---------------------------------------------------------------- conversions and round trips

#[test]
fn tum_and_euroc_readers_agree() {
    // Convert EuRoC lines to TUM by hand (reorder the quaternion, ns → s) and compare.
    let euroc_text: String = text(&evo("V102_groundtruth.csv")).lines().take(200).map(|l| format!("{l}\n")).collect();
    let mut tum_text = String::new();
    for line in euroc_text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (secs, nanos) = f[0].split_at(f[0].len() - 9);
        tum_text.push_str(&format!("{secs}.{nanos} {} {} {} {} {} {} {}\n", f[1], f[2], f[3], f[5], f[6], f[7], f[4]));
    }
    let a = parse_euroc(&euroc_text, Path::new("v102.csv")).unwrap();
    let b = parse_tum(&tum_text, Path::new("v102.tum")).unwrap();
    assert_eq!(a.len(), 199);
    assert_same(&a, &b, 1e-6, 1e-15);
    // and through the writers
    let c = parse_euroc(&write_euroc(&b), Path::new("w.csv")).unwrap();
    assert_same(&a, &c, 1e-6, 1e-15);
    let d = parse_tum(&write_tum(&a), Path::new("w.tum")).unwrap();
    assert_same(&a, &d, 0.0, 1e-15);
}

#[test]
fn write_read_round_trips() {
    let tum = read_trajectory_with(&evo("V102.txt"), None, &keep_first()).unwrap();
    let back = parse_tum(&write_tum(&tum), Path::new("w.tum")).unwrap();
    assert_eq!(back.stamps, tum.stamps);
    for (a, b) in tum.poses.iter().zip(&back.poses) {
        assert_eq!(a.translation, b.translation);
        assert!(rotation_gap(a, b) < 1e-12);
    }

    let kitti = read_kitti(&evo("KITTI_00_gt.txt"), None).unwrap();
    let back =
        parse_kitti(&write_kitti(&kitti), Path::new("p.txt"), &write_kitti_times(&kitti), Path::new("t.txt")).unwrap();
    assert_same(&kitti, &back, 0.0, 1e-12);

    let dir = tempfile::tempdir().unwrap();
    let poses = dir.path().join("run.txt");
    std::fs::write(&poses, write_kitti(&tum)).unwrap();
    std::fs::write(dir.path().join("run_times.txt"), write_kitti_times(&tum)).unwrap();
    let back = read_trajectory(&poses, None).unwrap();
    assert_same(&tum, &back, 0.0, 1e-12);
    // `times.txt` is the fallback name
    std::fs::rename(dir.path().join("run_times.txt"), dir.path().join("times.txt")).unwrap();
    assert_same(&tum, &read_kitti(&poses, None).unwrap(), 0.0, 1e-12);
}

#[test]
fn csv_columns_by_name() {
    let tum = read_tum(&evo("freiburg1_xyz-rgbdslam_drift_short.txt")).unwrap();
    // nanosecond stamps from the name suffix, position and quaternion columns in odd order
    let mut csv = String::from("Timestamp_ns, qw, qx, qy, qz, extra, X, Y, Z\n");
    for (t, p) in tum.stamps.iter().zip(&tum.poses) {
        let q = p.rotation.quaternion();
        let ns = (t * 1e9).round() as i64;
        csv.push_str(&format!(
            "{ns}, {}, {}, {}, {}, hello, {}, {}, {}\n",
            q.w, q.i, q.j, q.k, p.translation.x, p.translation.y, p.translation.z
        ));
    }
    let t = parse_csv(&csv, Path::new("a.csv")).unwrap();
    assert_same(&tum, &t, 1e-6, 1e-15);
    assert_eq!(detect(Path::new("a.txt"), &csv).unwrap(), TrajectoryFormat::Csv);

    // semicolons, a unit in brackets, p_ prefixes
    let semi = "time [ms];p_x;p_y;p_z;q_x;q_y;q_z;q_w\n1000;1;2;3;0;0;0;1\n2000;1;2;3;0;0;0;1\n";
    let t = parse_csv(semi, Path::new("b.csv")).unwrap();
    assert_eq!(t.stamps, vec![1.0, 2.0]);
    // explicit unit overrides the name
    let options = ReadOptions {
        csv: CsvOptions { time_unit: Some(TimeUnit::Seconds), delimiter: Some(';') },
        ..Default::default()
    };
    assert_eq!(parse_csv_with(semi, Path::new("b.csv"), &options).unwrap().stamps, vec![1000.0, 2000.0]);

    // ROS `rostopic echo -p` names
    let ros = "%time,field.pose.position.x,field.pose.position.y,field.pose.position.z,field.pose.orientation.x,field.pose.orientation.y,field.pose.orientation.z,field.pose.orientation.w\n\
               1500000000000000000,1,2,3,0,0,0,1\n";
    let t = parse_csv(ros, Path::new("r.csv")).unwrap();
    assert_eq!(t.stamps, vec![1.5e9]);
    assert_eq!(t.poses[0].translation.z, 3.0);

    // missing column: lists the expected names and the header found
    let e = err(parse_csv("Time,X,Y,Z\n0,1,2,3\n", Path::new("gps.csv")));
    assert_contains(&e, &["gps.csv:1:", "no column for qw", "qw, q_w", "the header has: time, x, y, z"]);
    let e = err(parse_csv("stamp,x,y,z,qx,qy,qz\n", Path::new("c.csv")));
    assert_contains(&e, &["no column for qw"]);
    let e = err(parse_csv("a,b\n", Path::new("c.csv")));
    assert_contains(&e, &["no column for time", "t, t_s"]);
}

// ---------------------------------------------------------------- corrupted TUM

/// The real fr1 ground truth, its lines, and a helper replacing line `n` (1-based).
fn fr1() -> (String, Vec<String>) {
    let t = text(&evo("freiburg1_xyz-groundtruth.txt"));
    let lines = t.lines().map(String::from).collect();
    (t, lines)
}

fn with_line(lines: &[String], n: usize, new: &str) -> String {
    let mut l = lines.to_vec();
    l[n - 1] = new.to_string();
    l.join("\n") + "\n"
}

#[test]
fn tum_corruptions() {
    let (full, lines) = fr1();
    let src = Path::new("fr1.tum");
    // line 17 is "1305031098.7959 1.3278 0.6296 1.6087 0.6139 0.6023 -0.3298 -0.3894"
    let f: Vec<&str> = lines[16].split_whitespace().collect();
    assert_eq!(f.len(), 8);

    let nan = format!("{} {} {} {} nan {} {} {}", f[0], f[1], f[2], f[3], f[5], f[6], f[7]);
    assert_eq!(
        err(parse_tum(&with_line(&lines, 17, &nan), src)),
        "fr1.tum:17: column 5 (qx): expected a finite number, got \"nan\""
    );
    let inf = format!("{} inf {} {} {} {} {} {}", f[0], f[2], f[3], f[4], f[5], f[6], f[7]);
    assert_contains(&err(parse_tum(&with_line(&lines, 17, &inf), src)), &["fr1.tum:17:", "column 2 (tx)", "\"inf\""]);
    let word = format!("{} {} {} {} {} {} {} qw", f[0], f[1], f[2], f[3], f[4], f[5], f[6]);
    assert_contains(&err(parse_tum(&with_line(&lines, 17, &word), src)), &[":17:", "column 8 (qw)", "finite number"]);

    let seven = f[..7].join(" ");
    assert_contains(&err(parse_tum(&with_line(&lines, 17, &seven), src)), &[":17:", "expected 8 columns", "found 7"]);
    let nine = format!("{} 0", lines[16]);
    assert_contains(&err(parse_tum(&with_line(&lines, 17, &nine), src)), &[":17:", "expected 8 columns", "found 9"]);
    let comma = lines[16].replace(' ', ",");
    assert_contains(&err(parse_tum(&with_line(&lines, 17, &comma), src)), &[":17:", "found 1"]);

    let zero = format!("{} {} {} {} 0 0 0 0", f[0], f[1], f[2], f[3]);
    assert_contains(&err(parse_tum(&with_line(&lines, 17, &zero), src)), &[":17:", "quaternion (qx qy qz qw) is zero"]);
    let scaled = format!("{} {} {} {} 0 0 0 2", f[0], f[1], f[2], f[3]);
    assert_contains(&err(parse_tum(&with_line(&lines, 17, &scaled), src)), &[":17:", "norm 2", "unit quaternion"]);
    // within tolerance: normalized
    let near = format!("{} {} {} {} 0 0 0 1.004", f[0], f[1], f[2], f[3]);
    let t = parse_tum(&with_line(&lines, 17, &near), src).unwrap();
    assert_eq!(t.poses[13].rotation.quaternion().w, 1.0);

    // duplicate stamp: line 18 gets the stamp of line 17
    let g: Vec<&str> = lines[17].split_whitespace().collect();
    let dup = format!("{} {}", f[0], g[1..].join(" "));
    assert_contains(
        &err(parse_tum(&with_line(&lines, 18, &dup), src)),
        &["fr1.tum:18:", "repeats the stamp of line 17"],
    );
    // non-monotonic: swap lines 17 and 18
    let mut swapped = lines.clone();
    swapped.swap(16, 17);
    let e = err(parse_tum(&(swapped.join("\n") + "\n"), src));
    assert_contains(&e, &["fr1.tum:18:", "is before stamp", "of line 17", "strictly increasing"]);

    // empty, comments only, blank
    for empty in ["", "\n\n", "# nothing\n# here\n", "   \n"] {
        assert_eq!(err(parse_tum(empty, src)), "fr1.tum: no poses: expected at least one data line");
    }
    // one line: a valid pose reads; a cut one does not
    assert_eq!(parse_tum(&lines[3], src).unwrap().len(), 1);
    assert_contains(&err(parse_tum(&lines[3][..20], src)), &["fr1.tum:1:", "expected 8 columns"]);

    // truncated after the 5th column of each tenth of the file: the last line has 5 columns
    let data_lines = lines.len() - 3;
    for k in 1..10 {
        let n = 3 + data_lines * k / 10; // 1-based line number
        let line = &lines[n - 1];
        let cut = line.match_indices(' ').nth(4).unwrap().0;
        let offset = full.lines().take(n - 1).map(|l| l.len() + 1).sum::<usize>() + cut;
        let e = err(parse_tum(&full[..offset], src));
        assert_contains(&e, &[&format!("fr1.tum:{n}:"), "expected 8 columns", "found 5"]);
    }
    // truncated at arbitrary bytes: an error or a shorter trajectory, never a panic
    for offset in (0..full.len()).step_by(997) {
        match parse_tum(&full[..offset], src) {
            Ok(t) => assert!(t.len() < 3000),
            Err(e) => assert!(e.to_string().starts_with("fr1.tum")),
        }
    }
}

#[test]
fn tum_file_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.tum");
    assert_contains(&err(read_tum(&missing)), &["missing.tum"]);
    let binary = dir.path().join("bin.tum");
    let mut bytes = b"1 0 0 0 0 0 0 1\n".to_vec();
    bytes.extend_from_slice(&[0xff, 0xfe, 0x00]);
    std::fs::write(&binary, bytes).unwrap();
    assert_contains(&err(read_tum(&binary)), &["bin.tum: byte 16", "UTF-8"]);
    // CRLF and a byte-order mark are fine
    let crlf = dir.path().join("crlf.tum");
    std::fs::write(&crlf, "\u{feff}# c\r\n1 0 0 0 0 0 0 1\r\n2 0 0 0 0 0 0 1\r\n").unwrap();
    assert_eq!(read_trajectory(&crlf, None).unwrap().stamps, vec![1.0, 2.0]);
}

// ---------------------------------------------------------------- corrupted KITTI

#[test]
fn kitti_corruptions() {
    let poses = text(&evo("KITTI_00_gt.txt"));
    let times = text(&evo("KITTI_00_gt_times.txt"));
    let pl: Vec<String> = poses.lines().take(50).map(String::from).collect();
    let tl: Vec<String> = times.lines().take(50).map(String::from).collect();
    let (ps, ts) = (Path::new("00.txt"), Path::new("times.txt"));
    let join = |l: &[String]| l.join("\n") + "\n";
    parse_kitti(&join(&pl), ps, &join(&tl), ts).unwrap();

    let f: Vec<&str> = pl[9].split_whitespace().collect();
    let eleven = f[..11].join(" ");
    assert_contains(
        &err(parse_kitti(&with_line(&pl, 10, &eleven), ps, &join(&tl), ts)),
        &["00.txt:10:", "expected 12 columns", "found 11"],
    );
    let mut nan = f.clone();
    nan[7] = "NaN";
    assert_contains(
        &err(parse_kitti(&with_line(&pl, 10, &nan.join(" ")), ps, &join(&tl), ts)),
        &["00.txt:10:", "column 8 (ty)", "\"NaN\""],
    );
    // a scaled rotation block is not a rotation
    let scaled: Vec<String> = f
        .iter()
        .enumerate()
        .map(|(k, v)| if k % 4 == 3 { v.to_string() } else { format!("{}", v.parse::<f64>().unwrap() * 1.1) })
        .collect();
    assert_contains(
        &err(parse_kitti(&with_line(&pl, 10, &scaled.join(" ")), ps, &join(&tl), ts)),
        &["00.txt:10:", "expected a rotation matrix"],
    );
    let zeros = "0 0 0 1 0 0 0 2 0 0 0 3";
    assert_contains(&err(parse_kitti(&with_line(&pl, 10, zeros), ps, &join(&tl), ts)), &["00.txt:10:", "rotation"]);
    // a reflection
    let reflection = "1 0 0 0 0 1 0 0 0 0 -1 0";
    assert_contains(&err(parse_kitti(&with_line(&pl, 10, reflection), ps, &join(&tl), ts)), &["00.txt:10:", "det"]);

    // line counts differ
    let e = err(parse_kitti(&join(&pl), ps, &join(&tl[..49]), ts));
    assert_contains(&e, &["times.txt", "49 stamps but 50 poses", "the times file is shorter"]);
    let e = err(parse_kitti(&join(&pl[..40]), ps, &join(&tl), ts));
    assert_contains(&e, &["00.txt", "40 poses but 50 stamps", "the poses file is shorter"]);

    // stamps
    assert_contains(
        &err(parse_kitti(&join(&pl), ps, &with_line(&tl, 7, &tl[4]), ts)),
        &["times.txt:7:", "is before stamp", "line 6"],
    );
    let mut dup = tl.clone();
    dup[7] = dup[6].clone();
    assert_contains(
        &err(parse_kitti(&join(&pl), ps, &join(&dup), ts)),
        &["times.txt:8:", "repeats the stamp of line 7"],
    );
    assert_contains(
        &err(parse_kitti(&join(&pl), ps, &with_line(&tl, 3, "0.2 0.3"), ts)),
        &["times.txt:3:", "expected 1 columns", "found 2"],
    );
    assert_contains(
        &err(parse_kitti(&join(&pl), ps, &with_line(&tl, 3, "later"), ts)),
        &["times.txt:3:", "column 1 (t)", "\"later\""],
    );

    // empty files
    assert_contains(&err(parse_kitti("", ps, &join(&tl), ts)), &["00.txt", "no poses"]);
    assert_contains(&err(parse_kitti(&join(&pl), ps, "\n", ts)), &["times.txt", "no stamps"]);
    // period
    assert_contains(&err(parse_kitti_with_period(&join(&pl), ps, 0.0)), &["period"]);
    assert_contains(&err(parse_kitti_with_period(&join(&pl), ps, f64::NAN)), &["period"]);
    assert_eq!(parse_kitti_with_period(&pl[0], ps, 0.1).unwrap().len(), 1);

    // truncated mid-line at each tenth: the last line has fewer than 12 columns
    for k in 1..10 {
        let n = 4541 * k / 10;
        let offset = poses.lines().take(n - 1).map(|l| l.len() + 1).sum::<usize>() + 30;
        let e = err(parse_kitti(&poses[..offset], ps, &times, ts));
        assert_contains(&e, &[&format!("00.txt:{n}:"), "expected 12 columns"]);
    }

    // through files: the times file is named in errors
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("seq.txt");
    std::fs::write(&p, join(&pl)).unwrap();
    std::fs::write(dir.path().join("seq_times.txt"), join(&tl[..10])).unwrap();
    assert_contains(&err(read_kitti(&p, None)), &["seq_times.txt", "10 stamps but 50 poses"]);
}

// ---------------------------------------------------------------- corrupted EuRoC and CSV

#[test]
fn euroc_corruptions() {
    let full = text(&evo("V102_groundtruth.csv"));
    let lines: Vec<String> = full.lines().take(100).map(String::from).collect();
    let src = Path::new("gt.csv");
    let f: Vec<&str> = lines[9].split(',').collect();
    assert_eq!(f.len(), 17);

    assert_contains(
        &err(parse_euroc(&with_line(&lines, 10, &f[..7].join(",")), src)),
        &["gt.csv:10:", "at least 8", "found 7"],
    );
    let mut g = f.clone();
    g[5] = "nan";
    assert_contains(
        &err(parse_euroc(&with_line(&lines, 10, &g.join(",")), src)),
        &["gt.csv:10:", "column 6 (q_RS_x)", "\"nan\""],
    );
    let mut g = f.clone();
    g[0] = "14037155249O7143168";
    assert_contains(
        &err(parse_euroc(&with_line(&lines, 10, &g.join(",")), src)),
        &["gt.csv:10:", "column 1 (timestamp [ns])"],
    );
    let mut g = f.clone();
    (g[4], g[5], g[6], g[7]) = ("0", "0", "0", "0");
    assert_contains(
        &err(parse_euroc(&with_line(&lines, 10, &g.join(",")), src)),
        &["gt.csv:10:", "quaternion (q_RS_w q_RS_x q_RS_y q_RS_z) is zero"],
    );
    let mut g = f.clone();
    g[4] = "1.5";
    assert_contains(&err(parse_euroc(&with_line(&lines, 10, &g.join(",")), src)), &["gt.csv:10:", "norm"]);
    let prev: Vec<&str> = lines[8].split(',').collect();
    let mut g = f.clone();
    g[0] = prev[0];
    assert_contains(
        &err(parse_euroc(&with_line(&lines, 10, &g.join(",")), src)),
        &["gt.csv:10:", "repeats the stamp of line 9"],
    );
    let mut g = f.clone();
    g[0] = "1403715524000000000";
    assert_contains(
        &err(parse_euroc(&with_line(&lines, 10, &g.join(",")), src)),
        &["gt.csv:10:", "is before", "line 9"],
    );
    assert_contains(&err(parse_euroc(&lines[0], src)), &["gt.csv: no poses"]);
    assert_contains(&err(parse_euroc("", src)), &["no poses"]);
    // 8-column estimate without a header; seconds when the header says so
    let est = "1403715524907143168,1,2,3,1,0,0,0\n1403715524912143104,1,2,3,1,0,0,0\n";
    assert_eq!(parse_euroc(est, src).unwrap().len(), 2);
    let secs = "#timestamp [s],x,y,z,qw,qx,qy,qz\n1.5,1,2,3,1,0,0,0\n";
    assert_eq!(parse_euroc(secs, src).unwrap().stamps, vec![1.5]);
    // truncated mid-line
    for k in 1..10 {
        let n = 1 + 16702 * k / 10;
        let offset = full.lines().take(n - 1).map(|l| l.len() + 1).sum::<usize>() + 40;
        assert_contains(&err(parse_euroc(&full[..offset], src)), &[&format!("gt.csv:{n}:"), "at least 8"]);
    }
}

#[test]
fn csv_corruptions() {
    let src = Path::new("c.csv");
    let good = "t,x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,0,1\n1,0,0,0,0,0,0,1\n";
    assert_eq!(parse_csv(good, src).unwrap().len(), 2);
    assert_contains(
        &err(parse_csv("t,x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,0\n", src)),
        &["c.csv:2:", "expected 8 columns (as in the header on line 1), found 7"],
    );
    assert_contains(
        &err(parse_csv("t,x,y,z,qx,qy,qz,qw\n0,0,0,nan,0,0,0,1\n", src)),
        &["c.csv:2:", "column 4 (z)", "\"nan\""],
    );
    assert_contains(
        &err(parse_csv("t,x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,0,0\n", src)),
        &["c.csv:2:", "quaternion (qx qy qz qw) is zero"],
    );
    assert_contains(
        &err(parse_csv("t,x,y,z,qx,qy,qz,qw\n1,0,0,0,0,0,0,1\n1,0,0,0,0,0,0,1\n", src)),
        &["c.csv:3:", "repeats the stamp of line 2"],
    );
    assert_contains(&err(parse_csv("t,x,y,z,qx,qy,qz,qw\n", src)), &["c.csv: no poses"]);
    assert_contains(&err(parse_csv("", src)), &["empty file", "header"]);
}

// ---------------------------------------------------------------- no panics on mutated input

/// A small deterministic generator (no external crate needed).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        self.0 >> 33
    }
}

#[test]
fn mutated_inputs_never_panic() {
    let sources = [
        text(&evo("freiburg1_xyz-groundtruth.txt")),
        text(&evo("KITTI_00_gt.txt")),
        text(&evo("V102_groundtruth.csv")),
        "Timestamp_ns, qw, qx, qy, qz, X, Y, Z\n1,1,0,0,0,1,2,3\n2,1,0,0,0,1,2,3\n".to_string(),
    ];
    let times = text(&evo("KITTI_00_gt_times.txt"));
    let alphabet = b" \n,.-+e0123456789nanif#\r\t\xff";
    let mut rng = Lcg(7);
    let src = Path::new("fuzz");
    for source in &sources {
        let bytes: Vec<u8> = source.as_bytes()[..source.len().min(3000)].to_vec();
        for _ in 0..400 {
            let mut b = bytes.clone();
            for _ in 0..1 + rng.next() % 4 {
                let at = (rng.next() as usize) % b.len();
                match rng.next() % 3 {
                    0 => b[at] = alphabet[(rng.next() as usize) % alphabet.len()],
                    1 => {
                        b.remove(at);
                    }
                    _ => b.truncate(at),
                }
                if b.is_empty() {
                    break;
                }
            }
            let s = String::from_utf8_lossy(&b);
            let _ = parse_tum(&s, src);
            let _ = parse_tum_with(&s, src, &keep_first());
            let _ = parse_euroc(&s, src);
            let _ = parse_csv(&s, src);
            let _ = parse_kitti(&s, src, &times, src);
            let _ = parse_kitti(&s, src, &s, src);
            let _ = detect(src, &s);
        }
    }
}
