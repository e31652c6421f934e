//! The content hash of a view's bytes, as the view store, the transport's view slots and the
//! renderer's reference-picture tests use it.

/// xxh3 of the bytes: fast, and the same value on every machine.
pub fn view_hash(bytes: &[u8]) -> u64 {
    xxhash_rust::xxh3::xxh3_64(bytes)
}
