//! PCD and PLY readers on the real PCL test clouds, hand-written fixtures (big-endian PLY,
//! faces, odd field layouts), writer round trips, and corrupted variants generated here from the
//! real files: all must fail with a located error and never panic.

// Expected values are copied digit for digit from the files they are read from.
#![allow(clippy::excessive_precision)]

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use rigcal_io::pointcloud::{
    pack_rgb, parse_pcd, parse_ply, read_pcd, read_ply, read_point_cloud, unpack_rgb, write_pcd, write_ply,
    write_ply_with, Channel, PcdEncoding, PlyEncoding,
};
use rigcal_io::{PointCloud, ReadError};

fn pcl(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/pointclouds/pcl").join(name)
}

fn bytes(name: &str) -> Vec<u8> {
    std::fs::read(pcl(name)).unwrap()
}

fn f32s(v: [f32; 3]) -> Vector3<f64> {
    Vector3::new(v[0].into(), v[1].into(), v[2].into())
}

fn err<T: std::fmt::Debug>(r: Result<T, ReadError>) -> String {
    match r {
        Ok(v) => panic!("expected an error, got {v:?}"),
        Err(e) => e.to_string(),
    }
}

/// The byte offset an error message names.
fn byte_of(message: &str) -> usize {
    let rest = &message[message.find(": byte ").unwrap() + 7..];
    rest[..rest.find(':').unwrap()].parse().unwrap()
}

fn assert_contains(message: &str, parts: &[&str]) {
    for p in parts {
        assert!(message.contains(p), "error {message:?} should contain {p:?}");
    }
}

/// Equality that treats NaN as equal to NaN (bitwise).
fn assert_same_cloud(a: &PointCloud, b: &PointCloud) {
    assert_eq!(a.len(), b.len());
    assert_eq!((a.width, a.height), (b.width, b.height));
    for (k, (p, q)) in a.points.iter().zip(&b.points).enumerate() {
        for i in 0..3 {
            assert_eq!(p[i].to_bits(), q[i].to_bits(), "point {k} axis {i}: {} vs {}", p[i], q[i]);
        }
    }
    let names = |c: &PointCloud| c.channels.iter().map(|c| c.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(a), names(b));
    for (c, d) in a.channels.iter().zip(&b.channels) {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&c.values), bits(&d.values), "channel {}", c.name);
    }
}

/// Offset just past the line containing `DATA`.
fn data_offset(b: &[u8]) -> usize {
    let at = b.windows(5).position(|w| w == b"DATA ").unwrap();
    at + b[at..].iter().position(|&c| c == b'\n').unwrap() + 1
}

/// Replaces header line `keyword …` of a PCD by `new`.
fn with_header_line(b: &[u8], keyword: &str, new: &str) -> Vec<u8> {
    let text = String::from_utf8_lossy(&b[..data_offset(b)]).into_owned();
    let header: Vec<String> =
        text.lines().map(|l| if l.starts_with(keyword) { new.to_string() } else { l.to_string() }).collect();
    let mut out = (header.join("\n") + "\n").into_bytes();
    out.extend_from_slice(&b[data_offset(b)..]);
    out
}

// ---------------------------------------------------------------- real PCD files

#[test]
fn ascii_pcd_files() {
    let bun0 = read_pcd(&pcl("bun0.pcd")).unwrap();
    assert_eq!(bun0.len(), 397);
    assert_eq!((bun0.width, bun0.height), (397, 1));
    // first data line: 0.0054215998 0.11349 0.040748999 -0.16884723 -0.45159745 -0.87609947 0.0030943851
    // (TYPE F SIZE 4: values are rounded to f32, as a binary file stores them)
    assert_eq!(bun0.points[0], f32s([0.0054215998, 0.11349, 0.040748999]));
    let names: Vec<&str> = bun0.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["normal_x", "normal_y", "normal_z", "curvature"]);
    assert_eq!(bun0.channel("normal_z").unwrap()[0], f64::from(-0.87609947f32));
    assert_eq!(bun0.channel("curvature").unwrap()[0], f64::from(0.0030943851f32));
    assert!(bun0.channels.iter().all(|c| c.values.len() == 397));
    assert!(bun0.is_dense());

    // (file, points, first point) — bun01..03, bun4 and bunny have v0.5 headers without VIEWPOINT
    let cases: [(&str, usize, [f32; 3]); 7] = [
        ("bunny.pcd", 397, [0.0054216, 0.11349, 0.040749]),
        ("bun01.pcd", 200, [0.0054216, 0.11349, 0.040749]),
        ("bun02.pcd", 217, [0.056079, 0.066335, 0.024122]),
        ("bun03.pcd", 197, [0.056079, 0.066335, 0.024122]),
        ("bun4.pcd", 361, [0.053026, 0.11349, 0.077131]),
        ("lamppost.pcd", 1771, [-10.0, 0.0, 0.0]),
        ("sac_plane_test.pcd", 3283, [1.068, 0.094720997, -0.016231]),
    ];
    for (name, n, first) in cases {
        let c = read_point_cloud(&pcl(name)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.len(), n, "{name}");
        assert_eq!(c.points[0], f32s(first), "{name}");
        assert!(c.is_dense());
    }
    let sac = read_pcd(&pcl("sac_plane_test.pcd")).unwrap();
    assert_eq!(sac.channel("normal_x").unwrap()[0], f64::from(-0.33680952f32));
}

#[test]
fn binary_pcd_files() {
    let k1 = read_pcd(&pcl("office1_keypoints.pcd")).unwrap();
    assert_eq!(k1.len(), 1318);
    assert_eq!(k1.points[0], Vector3::new(3.6486306190490723, 4.24565315246582, 0.45956555008888245));
    assert_eq!(k1.channel("intensity").unwrap()[0], 0.9396741986274719);
    assert_eq!(k1.channels.len(), 1);
    let k2 = read_point_cloud(&pcl("office2_keypoints.pcd")).unwrap();
    assert_eq!(k2.len(), 1123);
}

#[test]
fn binary_compressed_pcd_files() {
    // reference values from an independent LZF decoder (Python) over the same bytes
    let car = read_pcd(&pcl("car6.pcd")).unwrap();
    assert_eq!(car.len(), 10031);
    assert_eq!(car.points[0], Vector3::new(-36.63999938964844, -61.93000030517578, -6.340000152587891));
    assert_eq!(car.points[10030], Vector3::new(-39.5099983215332, -65.47000122070312, -6.949999809265137));
    let sum_x: f64 = car.points.iter().map(|p| p.x).sum();
    assert!((sum_x - (-375096.494964600)).abs() < 1e-6, "{sum_x}");
    assert!(car.channels.is_empty());

    let slice = read_pcd(&pcl("noisy_slice_displaced.pcd")).unwrap();
    assert_eq!(slice.len(), 3782);
    assert_eq!(slice.points[0], Vector3::new(1.0356245040893555, 0.7439574599266052, 1.2688339948654175));

    let office = read_point_cloud(&pcl("office1.pcd")).unwrap();
    assert_eq!(office.len(), 307200);
    assert_eq!((office.width, office.height), (640, 480));
    assert!(!office.is_dense());
    assert_eq!(office.points.iter().filter(|p| p.x.is_nan()).count(), 52744);
    assert_eq!(office.finite_points().count(), 307200 - 52744);
    let first = office.points.iter().position(|p| p.x.is_finite()).unwrap();
    assert_eq!(first, 8979);
    assert_eq!(office.points[first], Vector3::new(-2.2400128841400146, -1.6818710565567017, 3.9070000648498535));
    let rgb = office.channel("rgb").unwrap()[first];
    assert_eq!(rgb, 0xa69d93 as f64);
    assert_eq!(unpack_rgb(rgb), Some([0xa6, 0x9d, 0x93]));
    assert_eq!(pack_rgb([0xa6, 0x9d, 0x93]), rgb);
    let sum_x: f64 = office.finite_points().map(|p| p.x).sum();
    assert!((sum_x - (-46326.294224539)).abs() < 1e-5, "{sum_x}");
}

// ---------------------------------------------------------------- hand-written PCD layouts

#[test]
fn pcd_field_layouts() {
    // COUNT > 1, rgb as integer and as float bits, integer types, organized 2x1
    let float_rgb = f32::from_bits(0x00ff_0000);
    let ascii = format!(
        "# comment\nVERSION .7\nFIELDS x y z hist rgb label\nSIZE 4 4 4 4 4 2\nTYPE F F F F F U\nCOUNT 1 1 1 3 1 1\n\
         WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3 0.5 0.25 0.125 16711680 7\nnan nan nan 1 2 3 {float_rgb:e} 65535\n"
    );
    let c = parse_pcd(ascii.as_bytes(), Path::new("a.pcd")).unwrap();
    let names: Vec<&str> = c.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["hist_0", "hist_1", "hist_2", "rgb", "label"]);
    assert_eq!(c.channel("hist_2").unwrap(), [0.125, 3.0]);
    assert_eq!(c.channel("rgb").unwrap()[0], 16711680.0);
    assert_eq!(unpack_rgb(c.channel("rgb").unwrap()[0]), Some([255, 0, 0]));
    // a float-formatted rgb is taken as the bits of that float
    assert_eq!(c.channel("rgb").unwrap()[1], f64::from(0x00ff0000u32));
    assert!(c.points[1].x.is_nan());

    // binary with padding `_`, mixed integer types and F 8
    let mut b = b"VERSION 0.7\nFIELDS x y z _ ring t\nSIZE 8 8 8 1 2 4\nTYPE F F F U U I\nCOUNT 1 1 1 3 1 1\nWIDTH 1\nPOINTS 1\nDATA binary\n".to_vec();
    for v in [1.5f64, -2.25, 1e-300] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&[9, 9, 9]);
    b.extend_from_slice(&63u16.to_le_bytes());
    b.extend_from_slice(&(-5i32).to_le_bytes());
    let c = parse_pcd(&b, Path::new("b.pcd")).unwrap();
    assert_eq!(c.points[0], Vector3::new(1.5, -2.25, 1e-300));
    assert_eq!(c.channels.len(), 2);
    assert_eq!(c.channel("ring").unwrap(), [63.0]);
    assert_eq!(c.channel("t").unwrap(), [-5.0]);
    assert_eq!(c.point_times().unwrap().0, "t");
    // same cloud compressed (written by us), empty cloud
    let back = parse_pcd(&write_pcd(&c, PcdEncoding::BinaryCompressed), Path::new("c.pcd")).unwrap();
    assert_same_cloud(&c, &back);
    let empty = PointCloud::default();
    for e in [PcdEncoding::Ascii, PcdEncoding::Binary, PcdEncoding::BinaryCompressed] {
        assert_eq!(parse_pcd(&write_pcd(&empty, e), Path::new("e.pcd")).unwrap().len(), 0);
    }
}

// ---------------------------------------------------------------- round trips

/// A cloud with full-precision values, NaNs, colours and an organized shape.
fn synthetic() -> PointCloud {
    let n = 12;
    let points = (0..n)
        .map(|i| {
            if i == 5 {
                Vector3::new(f64::NAN, f64::NAN, f64::NAN)
            } else {
                Vector3::new(0.1 * i as f64, -1.0 / 3.0, 1e6 + i as f64 * std::f64::consts::PI)
            }
        })
        .collect();
    let channel = |name: &str, f: &dyn Fn(usize) -> f64| Channel { name: name.into(), values: (0..n).map(f).collect() };
    PointCloud {
        points,
        channels: vec![
            channel("intensity", &|i| i as f64 * 0.5),
            channel("red", &|i| (i * 20) as f64),
            channel("green", &|i| 255.0 - i as f64),
            channel("blue", &|_| 7.0),
            channel("rgb", &|i| pack_rgb([i as u8, 2, 3])),
            channel("time", &|i| 1e-7 * i as f64),
        ],
        width: 4,
        height: 3,
        stamp: None,
        frame_id: None,
    }
}

#[test]
fn pcd_round_trips() {
    let s = synthetic();
    for e in [PcdEncoding::Ascii, PcdEncoding::Binary, PcdEncoding::BinaryCompressed] {
        let written = write_pcd(&s, e);
        let back = parse_pcd(&written, Path::new("s.pcd")).unwrap();
        assert_same_cloud(&s, &back);
        let header = String::from_utf8_lossy(&written[..data_offset(&written)]).into_owned();
        assert!(header.contains("FIELDS x y z intensity red green blue rgb time\n"), "{header}");
        assert!(header.contains("TYPE F F F F F F F U F\n"), "{header}");
        assert!(header.contains("SIZE 8 8 8 4 4 4 4 4 8\n"), "{header}");
        assert!(header.contains("WIDTH 4\nHEIGHT 3\n"));
    }
    for name in ["bun0.pcd", "office1_keypoints.pcd", "car6.pcd", "office1.pcd"] {
        let c = read_pcd(&pcl(name)).unwrap();
        for e in [PcdEncoding::Ascii, PcdEncoding::Binary, PcdEncoding::BinaryCompressed] {
            let written = write_pcd(&c, e);
            let back = parse_pcd(&written, Path::new(name)).unwrap();
            assert_same_cloud(&c, &back);
            // f32 data stays f32 on disk
            assert!(String::from_utf8_lossy(&written[..200]).contains("SIZE 4 4 4"), "{name}");
        }
    }
    // compression actually compresses the organized Kinect cloud
    let office = read_pcd(&pcl("office1.pcd")).unwrap();
    assert!(write_pcd(&office, PcdEncoding::BinaryCompressed).len() < 307200 * 16 / 2);
}

#[test]
fn ply_round_trips() {
    let s = synthetic();
    let unorganized = |c: &PointCloud| PointCloud { width: c.len(), height: 1, ..c.clone() };
    for e in [PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian, PlyEncoding::BinaryBigEndian] {
        let written = write_ply_with(&s, e);
        let back = parse_ply(&written, Path::new("s.ply")).unwrap();
        assert_same_cloud(&unorganized(&s), &back);
        let text = String::from_utf8_lossy(&written);
        for line in [
            "property double x",
            "property float intensity",
            "property uchar red",
            "property uint rgb",
            "property double time",
        ] {
            assert!(text.contains(line), "{line}");
        }
        assert!(text.contains(&format!("format {} 1.0", e.name())));
    }
    assert_eq!(write_ply(&s, true), write_ply_with(&s, PlyEncoding::BinaryLittleEndian));
    assert_eq!(write_ply(&s, false), write_ply_with(&s, PlyEncoding::Ascii));
    for name in ["bun0.pcd", "office1_keypoints.pcd"] {
        let c = read_pcd(&pcl(name)).unwrap();
        for binary in [false, true] {
            let back = parse_ply(&write_ply(&c, binary), Path::new("x.ply")).unwrap();
            assert_same_cloud(&c, &back);
        }
    }
    // through files, picked by extension
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s.PLY");
    std::fs::write(&p, write_ply(&s, true)).unwrap();
    assert_same_cloud(&unorganized(&s), &read_point_cloud(&p).unwrap());
    let p = dir.path().join("s.cloud");
    std::fs::write(&p, write_ply(&s, false)).unwrap();
    assert_same_cloud(&unorganized(&s), &read_point_cloud(&p).unwrap());
    assert_same_cloud(&unorganized(&s), &read_ply(&p).unwrap());
}

// ---------------------------------------------------------------- hand-written PLY

/// Two vertices (float x y z, uchar red, int16 label, a vertex list) and one face, big-endian.
fn big_endian_fixture() -> Vec<u8> {
    let mut b = b"ply\r\nformat binary_big_endian 1.0\r\ncomment hand-written\r\nelement vertex 2\r\nproperty float x\r\n\
property float y\r\nproperty float z\r\nproperty uchar red\r\nproperty int16 label\r\nproperty list uint8 float32 extra\r\n\
element face 1\r\nproperty list uchar int vertex_indices\r\nend_header\r\n"
        .to_vec();
    for (x, y, z, red, label) in [(1.0f32, 2.0f32, 3.0f32, 200u8, -3i16), (-0.5, 0.25, 1e-3, 17, 300)] {
        for v in [x, y, z] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        b.push(red);
        b.extend_from_slice(&label.to_be_bytes());
        b.push(1);
        b.extend_from_slice(&9.5f32.to_be_bytes());
    }
    b.push(3);
    for i in [0i32, 1, 1] {
        b.extend_from_slice(&i.to_be_bytes());
    }
    b
}

#[test]
fn ply_big_endian_fixture() {
    let c = parse_ply(&big_endian_fixture(), Path::new("be.ply")).unwrap();
    assert_eq!(c.len(), 2);
    assert_eq!((c.width, c.height), (2, 1));
    assert_eq!(c.points[0], Vector3::new(1.0, 2.0, 3.0));
    assert_eq!(c.points[1], Vector3::new(-0.5, 0.25, f64::from(1e-3f32)));
    assert_eq!(c.channel("red").unwrap(), [200.0, 17.0]);
    assert_eq!(c.channel("label").unwrap(), [-3.0, 300.0]);
    assert!(c.channel("extra").is_none(), "vertex list properties are skipped");
    // the same bytes read little-endian give other values
    let mut le = big_endian_fixture();
    let at = le.windows(20).position(|w| w == b"binary_big_endian 1.").unwrap();
    le.splice(at..at + 17, b"binary_little_endian".iter().copied());
    let garbage = parse_ply(&le, Path::new("le.ply")).unwrap();
    assert_ne!(garbage.points[0], c.points[0]);
}

const CUBE: &str = "ply
format ascii 1.0
comment a unit cube with its faces
obj_info made by hand
element vertex 8
property float x
property float y
property float z
property uchar red
property uchar green
property uchar blue
element face 6
property list uchar int vertex_index
end_header
0 0 0 255 0 0
0 0 1 255 0 0
0 1 1 255 0 0
0 1 0 255 0 0
1 0 0 0 0 255
1 0 1 0 0 255
1 1 1 0 0 255
1 1 0 0 0 255
4 0 1 2 3
4 7 6 5 4
4 0 4 5 1
4 1 5 6 2
4 2 6 7 3
4 3 7 4 0
";

#[test]
fn ply_ascii_with_faces() {
    let c = parse_ply(CUBE.as_bytes(), Path::new("cube.ply")).unwrap();
    assert_eq!(c.len(), 8);
    assert_eq!(c.points[6], Vector3::new(1.0, 1.0, 1.0));
    assert_eq!(c.channel("blue").unwrap()[7], 255.0);
    // faces first, then vertices; an element without properties
    let faces_first =
        "ply\nformat ascii 1.0\nelement face 2\nproperty list uchar int vertex_index\nelement nothing 5\n\
                       element vertex 2\nproperty double x\nproperty double y\nproperty double z\nend_header\n\
                       3 0 1 1\n0\n0.1 0.2 0.3\n1e-300 -2 nan\n";
    let c = parse_ply(faces_first.as_bytes(), Path::new("f.ply")).unwrap();
    assert_eq!(c.points[0], Vector3::new(0.1, 0.2, 0.3));
    assert_eq!(c.points[1].x, 1e-300);
    assert!(c.points[1].z.is_nan());
}

// ---------------------------------------------------------------- corrupted PCD

#[test]
fn pcd_header_corruptions() {
    let b = bytes("bun0.pcd");
    let src = Path::new("bun0.pcd");
    let e = |data: &[u8]| err(parse_pcd(data, src));
    assert_contains(&e(b""), &["bun0.pcd: PCD header ends without a DATA line"]);
    assert_contains(&e(b"VERSION 0.7\n"), &["without a DATA line"]);
    assert_contains(&e(b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR"), &["bun0.pcd:1:", "not UTF-8"]);
    assert_contains(&e(b"ply\nformat ascii 1.0\n"), &["bun0.pcd:1:", "unknown PCD header keyword \"PLY\""]);
    assert_contains(
        &e(&with_header_line(&b, "FIELDS", "FIELDS x y normal_x normal_y normal_z curvature w")),
        &["bun0.pcd:3:", "no field z"],
    );
    assert_contains(
        &e(&with_header_line(&b, "SIZE", "SIZE 4 4 4 4 4 4")),
        &["bun0.pcd:4:", "SIZE: expected 7 entries", "got 6"],
    );
    assert_contains(
        &e(&with_header_line(&b, "TYPE", "TYPE F F F F F F X")),
        &["bun0.pcd:5:", "field curvature", "TYPE X with SIZE 4"],
    );
    assert_contains(&e(&with_header_line(&b, "SIZE", "SIZE 4 4 4 4 4 4 2")), &["bun0.pcd:5:", "TYPE F with SIZE 2"]);
    assert_contains(
        &e(&with_header_line(&b, "SIZE", "SIZE 4 4 4 4 4 4 four")),
        &["bun0.pcd:4:", "SIZE: expected a byte size, got \"four\""],
    );
    assert_contains(
        &e(&with_header_line(&b, "COUNT", "COUNT 1 1 1 1 1 1 0")),
        &["bun0.pcd:6:", "COUNT: expected an integer ≥ 1"],
    );
    assert_contains(&e(&with_header_line(&b, "COUNT", "COUNT 1 1 2 1 1 1 1")), &["field z: expected COUNT 1"]);
    assert_contains(
        &e(&with_header_line(&b, "COUNT", "COUNT 1 1 1 1 1 1 1000000000")),
        &["more than 65536 values per point"],
    );
    assert_contains(
        &e(&with_header_line(&b, "WIDTH", "WIDTH 396")),
        &["bun0.pcd:10:", "POINTS 397: expected WIDTH × HEIGHT = 396 × 1 = 396"],
    );
    assert_contains(
        &e(&with_header_line(&b, "WIDTH", "WIDTH nan")),
        &["bun0.pcd:7:", "WIDTH: expected a point count, got \"nan\""],
    );
    assert_contains(
        &e(&with_header_line(&b, "WIDTH", "WIDTH 1 2")),
        &["bun0.pcd:7:", "WIDTH: expected one value, got 2"],
    );
    assert_contains(
        &e(&with_header_line(&b, "VIEWPOINT", "VIEWPOINT 0 0 nan 1 0 0 0")),
        &["bun0.pcd:9:", "VIEWPOINT: expected 7 finite numbers"],
    );
    assert_contains(
        &e(&with_header_line(&b, "DATA", "DATA zip")),
        &["bun0.pcd:11:", "DATA: expected ascii, binary or binary_compressed, got \"zip\""],
    );
    assert_contains(
        &e(&with_header_line(&b, "FIELDS", "FIELDS x y z x normal_y normal_z curvature")),
        &["field x appears twice"],
    );
    assert_contains(&e(&with_header_line(&b, "WIDTH", "WIDTH 18446744073709551615")), &["POINTS 397"]);
    assert_contains(
        &e(&with_header_line(&b, "WIDTH", "WDTH 397")),
        &["bun0.pcd:7:", "unknown PCD header keyword \"WDTH\""],
    );
    // header truncated at every line boundary and mid-line
    let header_end = data_offset(&b);
    for cut in (1..header_end).step_by(7) {
        assert!(parse_pcd(&b[..cut], src).is_err(), "cut at {cut}");
    }
}

#[test]
fn pcd_ascii_corruptions() {
    let b = bytes("bun0.pcd");
    let src = Path::new("bun0.pcd");
    let text = String::from_utf8(b.clone()).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let replace = |n: usize, new: &str| {
        let mut l: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        l[n - 1] = new.to_string();
        (l.join("\n") + "\n").into_bytes()
    };
    // line 20 is a data line (data starts on line 12)
    let f: Vec<&str> = lines[19].split_whitespace().collect();
    assert_contains(
        &err(parse_pcd(&replace(20, &f[..6].join(" ")), src)),
        &["bun0.pcd:20:", "expected 7 values (x y z normal_x normal_y normal_z curvature), found 6"],
    );
    let word = format!("{} {} zed {}", f[0], f[1], f[3..].join(" "));
    assert_contains(
        &err(parse_pcd(&replace(20, &word), src)),
        &["bun0.pcd:20:", "column 3 (z): expected a number, got \"zed\""],
    );
    // NaN is a valid value in PCD (no return), not an error
    let nan = format!("nan nan nan {}", f[3..].join(" "));
    assert!(parse_pcd(&replace(20, &nan), src).unwrap().points[8].x.is_nan());
    // too many lines
    let mut more = b.clone();
    more.extend_from_slice(b"1 2 3 4 5 6 7\n");
    assert_contains(&err(parse_pcd(&more, src)), &["bun0.pcd:409:", "more data lines than POINTS = 397"]);
    // truncated after 3 values of a line at every tenth of the data, and at a line end
    for k in 1..10 {
        let n = 12 + 397 * k / 10;
        let start: usize = lines[..n - 1].iter().map(|l| l.len() + 1).sum();
        let cut = start + lines[n - 1].match_indices(' ').nth(2).unwrap().0;
        assert_contains(&err(parse_pcd(&b[..cut], src)), &[&format!("bun0.pcd:{n}:"), "found 3"]);
        assert_contains(
            &err(parse_pcd(&b[..start], src)),
            &[&format!("bun0.pcd:{n}:"), "expected 397 points (POINTS), the data ends after"],
        );
    }
    let mut bad = b.clone();
    let at = data_offset(&b) + 5;
    bad[at] = 0xff;
    assert_contains(&err(parse_pcd(&bad, src)), &["bun0.pcd:12:", "not UTF-8"]);
}

#[test]
fn pcd_binary_corruptions() {
    let b = bytes("office1_keypoints.pcd");
    let src = Path::new("kp.pcd");
    let data = data_offset(&b);
    assert_eq!(data, 186);
    for k in 0..10 {
        let cut = data + (b.len() - data) * k / 10;
        let e = err(parse_pcd(&b[..cut], src));
        assert_contains(
            &e,
            &[&format!("kp.pcd: byte {cut}:"), "expected 1318 points × 16 bytes = 21088 bytes", "(truncated)"],
        );
    }
    // absurd counts: no allocation, an error
    for width in ["4000000000000", "18446744073709551615"] {
        let huge = with_header_line(
            &with_header_line(&b, "WIDTH", &format!("WIDTH {width}")),
            "POINTS",
            &format!("POINTS {width}"),
        );
        let e = err(parse_pcd(&huge, src));
        assert!(e.contains("truncated") || e.contains("overflows"), "{e}");
    }
    let fields = with_header_line(&b, "SIZE", "SIZE 4 4 4 8");
    let fields = with_header_line(&fields, "TYPE", "TYPE F F F F");
    assert_contains(&err(parse_pcd(&fields, src)), &["1318 points × 20 bytes"]);
}

#[test]
fn pcd_compressed_corruptions() {
    let b = bytes("car6.pcd");
    let src = Path::new("car6.pcd");
    let data = data_offset(&b);
    // truncated at every tenth of the file (the LZF data is 61534 bytes from byte data + 8)
    for k in 0..10 {
        let cut = b.len() * k / 10;
        let e = err(parse_pcd(&b[..cut], src));
        if cut < data {
            continue; // header cut: covered by pcd_header_corruptions
        }
        assert_contains(&e, &["car6.pcd: byte", "binary_compressed"]);
        if cut >= data + 8 {
            assert_contains(&e, &["expected 61534 bytes of LZF data", "(truncated)"]);
        }
    }
    assert_contains(&err(parse_pcd(&b[..data + 5], src)), &[&format!("byte {data}:"), "expected 8 bytes of sizes"]);
    // uncompressed size disagrees with POINTS
    let mut bad = b.clone();
    bad[data + 4..data + 8].copy_from_slice(&120360u32.to_le_bytes());
    assert_contains(
        &err(parse_pcd(&bad, src)),
        &[
            &format!("byte {}:", data + 4),
            "uncompressed size 120360: expected POINTS × point size = 10031 × 12 = 120372",
        ],
    );
    // compressed size larger than the file
    let mut bad = b.clone();
    bad[data..data + 4].copy_from_slice(&70000u32.to_le_bytes());
    assert_contains(&err(parse_pcd(&bad, src)), &["expected 70000 bytes of LZF data"]);
    // corrupt LZF stream: a back reference at the very start
    let mut bad = b.clone();
    bad[data + 8] = 0xff;
    assert_contains(&err(parse_pcd(&bad, src)), &[&format!("byte {}:", data + 8), "LZF data: back reference"]);
    // a stream that ends early: claims more than its bytes decode to
    let mut bad = b.clone();
    bad[data..data + 4].copy_from_slice(&30000u32.to_le_bytes());
    assert_contains(&err(parse_pcd(&bad, src)), &["LZF data"]);
    // absurd claim: 1.2 GB from 10 bytes is refused before allocating
    let mut tiny = b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 100000000\nPOINTS 100000000\nDATA binary_compressed\n".to_vec();
    tiny.extend_from_slice(&10u32.to_le_bytes());
    tiny.extend_from_slice(&1_200_000_000u32.to_le_bytes());
    tiny.extend_from_slice(&[0; 10]);
    assert_contains(&err(parse_pcd(&tiny, src)), &["10 LZF bytes cannot hold 1200000000 bytes"]);
    // every byte flip in the LZF data: an error or a cloud of the right size, never a panic
    let office = bytes("noisy_slice_displaced.pcd");
    let d = data_offset(&office) + 8;
    for at in (d..office.len()).step_by(211) {
        let mut m = office.clone();
        m[at] ^= 0xa5;
        if let Ok(c) = parse_pcd(&m, src) {
            assert_eq!(c.len(), 3782);
        }
    }
}

// ---------------------------------------------------------------- corrupted PLY

#[test]
fn ply_corruptions() {
    let src = Path::new("c.ply");
    let e = |data: &[u8]| err(parse_ply(data, src));
    assert_contains(&e(b""), &["c.ply: byte 0:", "expected the PLY magic line \"ply\""]);
    assert_contains(&e(b"plx\nformat ascii 1.0\n"), &["byte 0:", "\"plx\\nformat ascii\""]);
    assert_contains(&e(&bytes("bun0.pcd")), &["byte 0:", "magic"]);
    assert_contains(&e(b"ply\n"), &["PLY header ends without end_header"]);
    assert_contains(&e(b"ply\nelement vertex 1\nproperty float x\nend_header\n"), &["c.ply:4:", "no format line"]);
    assert_contains(&e(b"ply\nformat ascii 2.0 x\n"), &["c.ply:2:", "unknown PLY header line \"format\""]);
    assert_contains(&e(b"ply\nformat binary_middle_endian 1.0\n"), &["c.ply:2:", "format \"binary_middle_endian\""]);
    assert_contains(&e(b"ply\nformat ascii 1.0\nproperty float x\n"), &["c.ply:3:", "property before any element"]);
    assert_contains(
        &e(b"ply\nformat ascii 1.0\nelement vertex -1\n"),
        &["c.ply:3:", "element vertex: expected an element count, got \"-1\""],
    );
    assert_contains(
        &e(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty half x\n"),
        &["c.ply:4:", "property type \"half\""],
    );
    assert_contains(
        &e(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty list float int i\n"),
        &["c.ply:4:", "integer count type"],
    );
    assert_contains(
        &e(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float x\n"),
        &["c.ply:5:", "property x appears twice"],
    );
    let no_z = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n";
    assert_contains(&e(no_z), &["c.ply:6:", "no scalar property z"]);
    assert_contains(&e(b"ply\nformat ascii 1.0\nelement face 0\nend_header\n"), &["no element vertex"]);

    // ascii: wrong values, truncated, list counts
    let cube = CUBE.as_bytes();
    let start = cube.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    for k in 1..10 {
        let cut = start + (cube.len() - start) * k / 10;
        let e = e(&cube[..cut]);
        assert_contains(&e, &["c.ply:", "the file ends"]);
        assert!(e.contains("element vertex") || e.contains("element face"), "{e}");
    }
    let bad = CUBE.replace("1 1 1 0 0 255", "1 one 1 0 0 255");
    assert_contains(
        &e(bad.as_bytes()),
        &["c.ply:21:", "element vertex 6 of 8, property y: expected a number, got \"one\""],
    );
    let bad = CUBE.replace("4 2 6 7 3", "-4 2 6 7 3");
    assert_contains(
        &e(bad.as_bytes()),
        &["c.ply:27:", "element face 4, list vertex_index: expected a count ≥ 0, got -4"],
    );
    let bad = CUBE.replace("4 2 6 7 3", "99 2 6 7 3");
    assert_contains(&e(bad.as_bytes()), &["element face", "expected a list item, the file ends"]);

    // binary: truncated at every tenth, absurd counts, list overflow
    let be = big_endian_fixture();
    let data = be.windows(12).position(|w| w == b"end_header\r\n").unwrap() + 12;
    for k in 0..10 {
        let cut = data + (be.len() - data) * k / 10;
        let m = e(&be[..cut]);
        assert_contains(&m, &["c.ply: byte ", "(truncated)"]);
        assert!(byte_of(&m) <= cut && byte_of(&m) + 8 >= cut, "{m}"); // where the value that is cut starts
    }
    let s = write_ply(&read_pcd(&pcl("bun0.pcd")).unwrap(), true);
    let data = s.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    for k in 0..10 {
        let cut = data + (s.len() - data) * k / 10;
        let m = e(&s[..cut]);
        assert_contains(&m, &["element vertex", "of 397", "(truncated)"]);
        assert!(byte_of(&m) <= cut && byte_of(&m) + 4 >= cut, "{m}");
    }
    let huge = String::from_utf8_lossy(&s).replace("element vertex 397", "element vertex 100000000000000");
    assert_contains(&e(huge.as_bytes()), &["of 100000000000000", "(truncated)"]);
    let mut face = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty uchar x\nproperty uchar y\nproperty uchar z\n\
element face 1\nproperty list uint int vertex_indices\nend_header\n\x01\x02\x03"
        .to_vec();
    face.extend_from_slice(&u32::MAX.to_le_bytes());
    face.extend_from_slice(&[0; 12]);
    assert_contains(&e(&face), &["element face 0 of 1, property vertex_indices", "(truncated)"]);
    let mut neg = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty uchar x\nproperty uchar y\nproperty uchar z\n\
element face 1\nproperty list char int vertex_indices\nend_header\n\x01\x02\x03\xff"
        .to_vec();
    neg.extend_from_slice(&[0; 12]);
    assert_contains(&e(&neg), &["element face 0, list vertex_indices: expected a count ≥ 0, got -1"]);
}

#[test]
fn file_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("none.pcd");
    assert_contains(&err(read_point_cloud(&missing)), &["none.pcd"]);
    assert_contains(&err(read_ply(&dir.path().join("none.ply"))), &["none.ply"]);
    let one = dir.path().join("one.pcd");
    std::fs::write(&one, "VERSION 0.7").unwrap();
    assert_contains(&err(read_point_cloud(&one)), &["one.pcd: PCD header ends without a DATA line"]);
}

// ---------------------------------------------------------------- no panics on mutated input

struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> usize {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 33) as usize
    }
}

#[test]
fn mutated_inputs_never_panic() {
    let clouds = [
        bytes("bun0.pcd")[..3000].to_vec(),
        bytes("office1_keypoints.pcd")[..2000].to_vec(),
        bytes("car6.pcd"),
        write_pcd(&synthetic(), PcdEncoding::BinaryCompressed),
        write_ply(&synthetic(), true),
        write_ply_with(&synthetic(), PlyEncoding::BinaryBigEndian),
        CUBE.as_bytes().to_vec(),
        big_endian_fixture(),
    ];
    let junk: &[&[u8]] = &[b"0", b"9", b"-1", b"4294967295", b"99999999999", b"nan", b" ", b"\n", b"\xff", b"list"];
    let mut rng = Lcg(11);
    let src = Path::new("fuzz");
    for cloud in &clouds {
        for _ in 0..300 {
            let mut b = cloud.clone();
            for _ in 0..1 + rng.next() % 3 {
                if b.is_empty() {
                    break;
                }
                // mutations concentrate on the header, where counts live
                let at =
                    if rng.next().is_multiple_of(2) { rng.next() % b.len().min(300) } else { rng.next() % b.len() };
                match rng.next() % 4 {
                    0 => b[at] = rng.next() as u8,
                    1 => {
                        let j = junk[rng.next() % junk.len()];
                        b.splice(at..(at + 1).min(b.len()), j.iter().copied());
                    }
                    2 => {
                        b.remove(at);
                    }
                    _ => b.truncate(at),
                }
            }
            let _ = parse_pcd(&b, src);
            let _ = parse_ply(&b, src);
        }
    }
}
