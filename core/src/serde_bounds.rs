//! Deserialisers that never trust a length field.
//!
//! A database file is untrusted input, and serde's own impls size their allocations from the
//! lengths the input claims. The two functions here, named in `#[serde(deserialize_with =
//! ...)]` on every string and sequence field of the stored tables (the database's metadata, its
//! skeletons and its view set), allocate only for what the input really holds.

use serde::Deserialize;

/// Deserialises a string through `deserialize_str`, so that a binary decoder borrows it from the
/// input and allocates only its real length, never a length field's claim.
pub fn bounded_string<'de, D: serde::Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    struct StrVisitor;
    impl serde::de::Visitor<'_> for StrVisitor {
        type Value = String;
        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("a string")
        }
        fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<String, E> {
            Ok(v.to_owned())
        }
    }
    d.deserialize_str(StrVisitor)
}

/// Deserialises a sequence without trusting its length field: elements are pushed as they
/// decode, so a binary decoder allocates only for elements really present in the input. (serde's
/// own `Vec` impl pre-allocates up to 1 MiB from the claimed length, which let a 2 KB file with a
/// length field of 2^60 allocate a megabyte before failing.)
pub fn bounded_vec<'de, D, T>(d: D) -> Result<Vec<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    struct SeqVisitor<T>(std::marker::PhantomData<T>);
    impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for SeqVisitor<T> {
        type Value = Vec<T>;
        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("a sequence")
        }
        fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<T>, A::Error> {
            let mut out = Vec::new();
            while let Some(element) = seq.next_element()? {
                out.push(element);
            }
            Ok(out)
        }
    }
    d.deserialize_seq(SeqVisitor(std::marker::PhantomData))
}
