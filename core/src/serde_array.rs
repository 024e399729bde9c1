//! Serde for `[f32; N]` of any `N` (serde's own impls stop at 32), as a tuple of `N`: the
//! same bytes postcard writes for a shorter array. Feature `serde` only.

use core::fmt;
use core::marker::PhantomData;

use serde::de::{Error, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserializer, Serializer};

/// `#[serde(with = "crate::serde_array")]` on a `[f32; N]` field.
pub fn serialize<S: Serializer, const N: usize>(values: &[f32; N], serializer: S) -> Result<S::Ok, S::Error> {
    let mut tuple = serializer.serialize_tuple(N)?;
    for v in values {
        tuple.serialize_element(v)?;
    }
    tuple.end()
}

/// See [`serialize`].
pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(deserializer: D) -> Result<[f32; N], D::Error> {
    struct ArrayVisitor<const N: usize>(PhantomData<[f32; N]>);
    impl<'de, const N: usize> Visitor<'de> for ArrayVisitor<N> {
        type Value = [f32; N];
        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            write!(f, "{N} f32 values")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let mut out = [0.0f32; N];
            for (i, slot) in out.iter_mut().enumerate() {
                *slot = seq.next_element()?.ok_or_else(|| A::Error::invalid_length(i, &self))?;
            }
            Ok(out)
        }
    }
    deserializer.deserialize_tuple(N, ArrayVisitor::<N>(PhantomData))
}
