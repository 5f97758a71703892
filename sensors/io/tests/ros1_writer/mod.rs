//! A small ROS 1 bag (format 2.0) writer for the tests, written from the format description of
//! the ROS wiki (`Bags/Format/2.0`) independently of the reader in `rigcal-io`, and the ROS 1
//! serialization of the messages the tests write (field order of the `.msg` definitions).

#![allow(dead_code)]

use std::io::Write;

/// A chunk's compression.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    None,
    Bz2,
    Lz4,
}

/// A connection (one publisher of a topic).
#[derive(Clone, Debug)]
pub struct Conn {
    pub id: u32,
    pub topic: String,
    pub type_name: String,
}

impl Conn {
    pub fn new(id: u32, topic: &str, type_name: &str) -> Self {
        Self { id, topic: topic.into(), type_name: type_name.into() }
    }
}

/// A message to write: connection id, record time (ns), serialized message.
#[derive(Clone, Debug)]
pub struct Msg {
    pub conn: u32,
    pub time_ns: u64,
    pub data: Vec<u8>,
}

fn field(name: &str, value: &[u8]) -> Vec<u8> {
    let mut b = ((name.len() + 1 + value.len()) as u32).to_le_bytes().to_vec();
    b.extend_from_slice(name.as_bytes());
    b.push(b'=');
    b.extend_from_slice(value);
    b
}

fn fields(list: &[(&str, Vec<u8>)]) -> Vec<u8> {
    list.iter().flat_map(|(n, v)| field(n, v)).collect()
}

/// `header_len · header · data_len · data`.
pub fn record(header: &[(&str, Vec<u8>)], data: &[u8]) -> Vec<u8> {
    let h = fields(header);
    let mut b = (h.len() as u32).to_le_bytes().to_vec();
    b.extend(h);
    b.extend((data.len() as u32).to_le_bytes());
    b.extend_from_slice(data);
    b
}

/// A ROS 1 `time` (u32 sec, u32 nsec).
pub fn time(ns: u64) -> Vec<u8> {
    let mut b = ((ns / 1_000_000_000) as u32).to_le_bytes().to_vec();
    b.extend(((ns % 1_000_000_000) as u32).to_le_bytes());
    b
}

fn connection_record(c: &Conn) -> Vec<u8> {
    let data = fields(&[
        ("topic", c.topic.as_bytes().to_vec()),
        ("type", c.type_name.as_bytes().to_vec()),
        ("md5sum", b"0123456789abcdef0123456789abcdef".to_vec()),
        ("message_definition", b"# written by the test\n".to_vec()),
    ]);
    record(&[("op", vec![0x07]), ("conn", c.id.to_le_bytes().to_vec()), ("topic", c.topic.as_bytes().to_vec())], &data)
}

fn compress(c: Compression, data: &[u8]) -> Vec<u8> {
    match c {
        Compression::None => data.to_vec(),
        Compression::Bz2 => {
            let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::default());
            e.write_all(data).unwrap();
            e.finish().unwrap()
        }
        Compression::Lz4 => {
            let mut e = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
            e.write_all(data).unwrap();
            let (out, r) = e.finish();
            r.unwrap();
            out
        }
    }
}

/// Writes a bag: `chunks` in order, each with its compression and messages; connections are
/// written in the first chunk that uses them and again in the index section. With
/// `index = false` the bag is left as an unfinished recording (`index_pos` 0, no index).
pub fn write_bag(conns: &[Conn], chunks: &[(Compression, Vec<Msg>)], index: bool) -> Vec<u8> {
    let mut out = b"#ROSBAG V2.0\n".to_vec();
    let header_at = out.len();
    out.extend(bag_header(0, 0, 0));
    let mut written = std::collections::BTreeSet::new();
    let mut infos = Vec::new();
    for (compression, msgs) in chunks {
        let mut inner = Vec::new();
        let mut index_data: std::collections::BTreeMap<u32, Vec<(u64, u32)>> = Default::default();
        for m in msgs {
            if written.insert(m.conn) {
                let c = conns.iter().find(|c| c.id == m.conn).expect("declared connection");
                inner.extend(connection_record(c));
            }
            index_data.entry(m.conn).or_default().push((m.time_ns, inner.len() as u32));
            inner.extend(record(
                &[("op", vec![0x02]), ("conn", m.conn.to_le_bytes().to_vec()), ("time", time(m.time_ns))],
                &m.data,
            ));
        }
        let pos = out.len() as u64;
        let packed = compress(*compression, &inner);
        let name = match compression {
            Compression::None => "none",
            Compression::Bz2 => "bz2",
            Compression::Lz4 => "lz4",
        };
        out.extend(record(
            &[
                ("op", vec![0x05]),
                ("compression", name.as_bytes().to_vec()),
                ("size", (inner.len() as u32).to_le_bytes().to_vec()),
            ],
            &packed,
        ));
        for (conn, entries) in &index_data {
            let data: Vec<u8> =
                entries.iter().flat_map(|(t, off)| [time(*t), off.to_le_bytes().to_vec()].concat()).collect();
            out.extend(record(
                &[
                    ("op", vec![0x04]),
                    ("ver", 1u32.to_le_bytes().to_vec()),
                    ("conn", conn.to_le_bytes().to_vec()),
                    ("count", (entries.len() as u32).to_le_bytes().to_vec()),
                ],
                &data,
            ));
        }
        let start = msgs.iter().map(|m| m.time_ns).min().unwrap_or(0);
        let end = msgs.iter().map(|m| m.time_ns).max().unwrap_or(0);
        let counts: Vec<(u32, u32)> = index_data.iter().map(|(c, e)| (*c, e.len() as u32)).collect();
        infos.push((pos, start, end, counts));
    }
    if !index {
        return out;
    }
    let index_pos = out.len() as u64;
    for c in conns {
        out.extend(connection_record(c));
    }
    for (pos, start, end, counts) in &infos {
        let data: Vec<u8> = counts.iter().flat_map(|(c, n)| [c.to_le_bytes(), n.to_le_bytes()].concat()).collect();
        out.extend(record(
            &[
                ("op", vec![0x06]),
                ("ver", 1u32.to_le_bytes().to_vec()),
                ("chunk_pos", pos.to_le_bytes().to_vec()),
                ("start_time", time(*start)),
                ("end_time", time(*end)),
                ("count", (counts.len() as u32).to_le_bytes().to_vec()),
            ],
            &data,
        ));
    }
    let header = bag_header(index_pos, conns.len() as u32, infos.len() as u32);
    out.splice(header_at..header_at + header.len(), header);
    out
}

/// The bag header record, its header and data padded to 4096 bytes as rosbag writes it.
fn bag_header(index_pos: u64, conn_count: u32, chunk_count: u32) -> Vec<u8> {
    let h = fields(&[
        ("op", vec![0x03]),
        ("index_pos", index_pos.to_le_bytes().to_vec()),
        ("conn_count", conn_count.to_le_bytes().to_vec()),
        ("chunk_count", chunk_count.to_le_bytes().to_vec()),
    ]);
    let pad = 4096 - h.len();
    let mut b = (h.len() as u32).to_le_bytes().to_vec();
    b.extend(h);
    b.extend((pad as u32).to_le_bytes());
    b.extend(std::iter::repeat_n(b' ', pad));
    b
}

/// ROS 1 serialization, little-endian, no padding.
#[derive(Default)]
pub struct Ser(pub Vec<u8>);

impl Ser {
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    pub fn f64s(&mut self, v: &[f64]) -> &mut Self {
        for x in v {
            self.f64(*x);
        }
        self
    }
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32);
        self.0.extend_from_slice(s.as_bytes());
        self
    }
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.u32(b.len() as u32);
        self.0.extend_from_slice(b);
        self
    }
    /// `std_msgs/Header`: `uint32 seq; time stamp; string frame_id`.
    pub fn header(&mut self, seq: u32, sec: u32, nsec: u32, frame: &str) -> &mut Self {
        self.u32(seq).u32(sec).u32(nsec).string(frame)
    }
}

/// The content of an Imu message: stamp, orientation (x y z w), angular velocity, linear
/// acceleration and the covariance given to both.
#[derive(Clone, Copy, Debug)]
pub struct ImuRow {
    pub sec: u32,
    pub nsec: u32,
    pub q: [f64; 4],
    pub gyro: [f64; 3],
    pub acc: [f64; 3],
    pub cov: [f64; 9],
}

/// A ROS 1 `sensor_msgs/Imu`: header, orientation (x y z w), its covariance (zeros), angular
/// velocity, its covariance, linear acceleration, its covariance.
pub fn imu(seq: u32, frame: &str, r: &ImuRow) -> Vec<u8> {
    let mut s = Ser::default();
    s.header(seq, r.sec, r.nsec, frame).f64s(&r.q).f64s(&[0.0; 9]).f64s(&r.gyro).f64s(&r.cov);
    s.f64s(&r.acc).f64s(&r.cov);
    s.0
}

/// A `sensor_msgs/PointField`: name, offset, datatype, count.
pub struct Field<'a>(pub &'a str, pub u32, pub u8, pub u32);

/// A ROS 1 `sensor_msgs/PointCloud2` (one row): header, height, width, fields, is_bigendian,
/// point_step, row_step, data, is_dense.
pub fn point_cloud2(
    seq: u32,
    sec: u32,
    nsec: u32,
    frame: &str,
    fields: &[Field<'_>],
    point_step: u32,
    data: &[u8],
) -> Vec<u8> {
    let width = data.len() as u32 / point_step;
    let mut s = Ser::default();
    s.header(seq, sec, nsec, frame).u32(1).u32(width).u32(fields.len() as u32);
    for f in fields {
        s.string(f.0).u32(f.1).u8(f.2).u32(f.3);
    }
    s.u8(0).u32(point_step).u32(point_step * width).bytes(data).u8(1);
    s.0
}
