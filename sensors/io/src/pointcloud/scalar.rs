//! Scalar types of point fields (PCD `TYPE`/`SIZE`, PLY property types), their decoding from
//! bytes of either endianness, their encoding, and the narrowest lossless type for writing.
//!
//! All values become `f64`: exact for every 8/16/32-bit type and for 64-bit integers up to 2⁵³
//! in magnitude; larger 64-bit integers round to the nearest f64.

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

/// Byte order of binary data.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Endian {
    /// Least significant byte first.
    Little,
    /// Most significant byte first.
    Big,
}

/// A scalar type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

macro_rules! decode_as {
    ($t:ty, $bytes:expr, $endian:expr) => {{
        let array = <[u8; std::mem::size_of::<$t>()]>::try_from($bytes).ok()?;
        match $endian {
            Endian::Little => <$t>::from_le_bytes(array) as f64,
            Endian::Big => <$t>::from_be_bytes(array) as f64,
        }
    }};
}

macro_rules! encode_as {
    ($t:ty, $v:expr, $endian:expr, $out:expr) => {{
        let v = $v as $t;
        match $endian {
            Endian::Little => $out.extend_from_slice(&v.to_le_bytes()),
            Endian::Big => $out.extend_from_slice(&v.to_be_bytes()),
        }
    }};
}

impl Scalar {
    /// Size in bytes.
    pub(crate) fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::I64 | Scalar::U64 | Scalar::F64 => 8,
        }
    }

    /// Whether the type is an integer type.
    pub(crate) fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// The value of `bytes` (exactly [`size`](Self::size) of them, else `None`).
    pub(crate) fn decode(self, bytes: &[u8], endian: Endian) -> Option<f64> {
        Some(match self {
            Scalar::I8 => decode_as!(i8, bytes, endian),
            Scalar::U8 => decode_as!(u8, bytes, endian),
            Scalar::I16 => decode_as!(i16, bytes, endian),
            Scalar::U16 => decode_as!(u16, bytes, endian),
            Scalar::I32 => decode_as!(i32, bytes, endian),
            Scalar::U32 => decode_as!(u32, bytes, endian),
            Scalar::I64 => decode_as!(i64, bytes, endian),
            Scalar::U64 => decode_as!(u64, bytes, endian),
            Scalar::F32 => decode_as!(f32, bytes, endian),
            Scalar::F64 => decode_as!(f64, bytes, endian),
        })
    }

    /// Appends `v` in this type (integers saturate, NaN becomes 0 for them).
    pub(crate) fn encode(self, v: f64, endian: Endian, out: &mut Vec<u8>) {
        match self {
            Scalar::I8 => encode_as!(i8, v, endian, out),
            Scalar::U8 => encode_as!(u8, v, endian, out),
            Scalar::I16 => encode_as!(i16, v, endian, out),
            Scalar::U16 => encode_as!(u16, v, endian, out),
            Scalar::I32 => encode_as!(i32, v, endian, out),
            Scalar::U32 => encode_as!(u32, v, endian, out),
            Scalar::I64 => encode_as!(i64, v, endian, out),
            Scalar::U64 => encode_as!(u64, v, endian, out),
            Scalar::F32 => encode_as!(f32, v, endian, out),
            Scalar::F64 => encode_as!(f64, v, endian, out),
        }
    }

    /// `v` as text in this type: integers as integers, floats in shortest round-trip form,
    /// non-finite values as `nan`, `inf`, `-inf`.
    pub(crate) fn text(self, v: f64) -> String {
        if v.is_nan() {
            return "nan".into();
        }
        if v.is_infinite() {
            return if v > 0.0 { "inf".into() } else { "-inf".into() };
        }
        match self {
            Scalar::F32 => format!("{}", v as f32),
            Scalar::F64 => format!("{v}"),
            _ => format!("{v:.0}"),
        }
    }

    /// The PCD type of `TYPE` letter `kind` and `SIZE` `size`.
    pub(crate) fn from_pcd(kind: &str, size: usize) -> Option<Self> {
        Some(match (kind, size) {
            ("I", 1) => Scalar::I8,
            ("U", 1) => Scalar::U8,
            ("I", 2) => Scalar::I16,
            ("U", 2) => Scalar::U16,
            ("I", 4) => Scalar::I32,
            ("U", 4) => Scalar::U32,
            ("I", 8) => Scalar::I64,
            ("U", 8) => Scalar::U64,
            ("F", 4) => Scalar::F32,
            ("F", 8) => Scalar::F64,
            _ => return None,
        })
    }

    /// The PCD `TYPE` letter.
    pub(crate) fn pcd_letter(self) -> char {
        match self {
            Scalar::I8 | Scalar::I16 | Scalar::I32 | Scalar::I64 => 'I',
            Scalar::U8 | Scalar::U16 | Scalar::U32 | Scalar::U64 => 'U',
            Scalar::F32 | Scalar::F64 => 'F',
        }
    }

    /// The PLY type called `name` (`char`/`int8`, `uchar`/`uint8`, `short`/`int16`,
    /// `ushort`/`uint16`, `int`/`int32`, `uint`/`uint32`, `float`/`float32`, `double`/`float64`,
    /// and the `int64`/`uint64` extension).
    pub(crate) fn from_ply(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "int64" | "long" => Scalar::I64,
            "uint64" | "ulong" => Scalar::U64,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    /// The PLY name of the type.
    pub(crate) fn ply_name(self) -> &'static str {
        match self {
            Scalar::I8 => "char",
            Scalar::U8 => "uchar",
            Scalar::I16 => "short",
            Scalar::U16 => "ushort",
            Scalar::I32 => "int",
            Scalar::U32 => "uint",
            Scalar::I64 => "int64",
            Scalar::U64 => "uint64",
            Scalar::F32 => "float",
            Scalar::F64 => "double",
        }
    }

    /// A value parsed from text, as stored in this type: rounded to f32 for `F32` (so ascii and
    /// binary files with the same declared types give the same values); unchanged otherwise.
    pub(crate) fn round_text_value(self, v: f64) -> f64 {
        if self == Scalar::F32 {
            f64::from(v as f32)
        } else {
            v
        }
    }

    /// `F32` if every value survives a round trip through f32 (NaN and infinities do), else `F64`.
    pub(crate) fn narrowest_float(values: impl IntoIterator<Item = f64>) -> Self {
        let exact = values.into_iter().all(|v| v.is_nan() || f64::from(v as f32) == v);
        if exact {
            Scalar::F32
        } else {
            Scalar::F64
        }
    }

    /// `int` if every value is an integer in `[min, max]`.
    pub(crate) fn all_integers_in(values: impl IntoIterator<Item = f64>, min: f64, max: f64) -> bool {
        values.into_iter().all(|v| v.fract() == 0.0 && v >= min && v <= max)
    }
}
