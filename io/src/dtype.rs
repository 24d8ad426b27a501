//! How weight files store their floats: the one conversion to f32 that the torch, safetensors
//! and ONNX readers share.

/// How a weight file stores its floats (little-endian); every network reader turns them into
/// f32 here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum StoredFloat {
    /// IEEE binary32.
    F32,
    /// IEEE binary64, rounded to the nearest f32.
    F64,
    /// IEEE binary16.
    F16,
    /// bfloat16.
    Bf16,
}

impl StoredFloat {
    /// Bytes per value.
    pub(crate) fn size(self) -> usize {
        match self {
            StoredFloat::F32 => 4,
            StoredFloat::F64 => 8,
            StoredFloat::F16 | StoredFloat::Bf16 => 2,
        }
    }

    /// The values in `bytes` as f32; a trailing partial value (which every caller rejects
    /// first) is ignored.
    pub(crate) fn to_f32(self, bytes: &[u8]) -> Vec<f32> {
        match self {
            StoredFloat::F32 => bytes.as_chunks::<4>().0.iter().map(|b| f32::from_le_bytes(*b)).collect(),
            StoredFloat::F64 => {
                bytes.as_chunks::<8>().0.iter().map(|b| f64::from_le_bytes(*b) as f32).collect()
            }
            StoredFloat::F16 => {
                bytes.as_chunks::<2>().0.iter().map(|b| half::f16::from_le_bytes(*b).to_f32()).collect()
            }
            StoredFloat::Bf16 => {
                bytes.as_chunks::<2>().0.iter().map(|b| half::bf16::from_le_bytes(*b).to_f32()).collect()
            }
        }
    }
}
