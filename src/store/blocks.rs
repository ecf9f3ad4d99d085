//! How samples lie in a samples tree: in blocks of up to [`BLOCK`] samples
//! per value, keyed by owner then the big-endian arrival index (0-based,
//! per owner) of the block's first sample. sled's write path costs memory
//! per key (one key per sample made a 100,000-sample batch cost 500 MB), so
//! a batch becomes a few hundred values; the index in the key lets a page,
//! the most recent samples or the samples from a position on be read
//! without decoding the rest.
//!
//! A batch first fills the owner's last block, if it has room, so small
//! batches (a rover's five samples at a time) make one key per [`BLOCK`]
//! samples too, not one per batch.
//!
//! Beside its blocks an owner has its sample count (`owner, 1`) and, for a
//! domain, the data version of its last batch (`owner, 2`); for its keyed
//! batches the receipts (`owner, 3, key`), the order they were kept in
//! (`owner, 4, n`) and how many were ever kept (`owner, 5`), so that only
//! the most recent [`crate::domain::RECEIPTS_KEPT`] stay: sled's memory
//! grows with its keys, and one receipt per batch kept for ever made a
//! rover streaming keyed batches grow the service by about 1.5 kB a batch.

use crate::samples::Sample;

/// Most samples in one block.
pub const BLOCK: usize = 512;

/// The key prefix of an owner's blocks.
pub fn owner_prefix(owner: &str) -> Vec<u8> {
    tagged(owner, 0)
}

/// `owner, tag`: every key family of an owner starts so.
fn tagged(owner: &str, tag: u8) -> Vec<u8> {
    let mut k = owner.as_bytes().to_vec();
    k.push(tag);
    k
}

/// The key of the block whose first sample has arrival index `first`.
pub fn block_key(owner: &str, first: u64) -> Vec<u8> {
    let mut k = owner_prefix(owner);
    k.extend_from_slice(&first.to_be_bytes());
    k
}

/// The arrival index of a block key's first sample.
pub fn block_first(key: &[u8]) -> u64 {
    key.len()
        .checked_sub(8)
        .and_then(|at| <[u8; 8]>::try_from(&key[at..]).ok())
        .map_or(0, u64::from_be_bytes)
}

/// Where an owner's sample count is kept: `owner, 1` sorts after every
/// `owner, 0, index`, and names hold no control characters, so no other
/// owner's keys fall between.
pub fn count_key(owner: &str) -> Vec<u8> {
    tagged(owner, 1)
}

/// Where a domain's data version as of its last sample batch is kept.
pub fn version_key(owner: &str) -> Vec<u8> {
    tagged(owner, 2)
}

/// Where the receipt of an owner's keyed batch is kept (`owner, 3, key`),
/// next to its samples so one write stores both and a delete removes both.
pub fn receipt_key(owner: &str, key: &str) -> Vec<u8> {
    let mut k = receipt_prefix(owner);
    k.extend_from_slice(key.as_bytes());
    k
}

/// The prefix of every receipt key of an owner.
pub fn receipt_prefix(owner: &str) -> Vec<u8> {
    tagged(owner, 3)
}

/// Where the batch key of an owner's `n`-th kept receipt (0-based) is
/// named (`owner, 4, n`): the order in which receipts are forgotten.
pub fn receipt_order_key(owner: &str, n: u64) -> Vec<u8> {
    let mut k = receipt_order_prefix(owner);
    k.extend_from_slice(&n.to_be_bytes());
    k
}

/// The prefix of every receipt order key of an owner.
pub fn receipt_order_prefix(owner: &str) -> Vec<u8> {
    tagged(owner, 4)
}

/// Where an owner's count of receipts ever kept is (`owner, 5`).
pub fn receipt_count_key(owner: &str) -> Vec<u8> {
    tagged(owner, 5)
}

/// The prefix of each key family of an owner (blocks, count, version,
/// receipts, their order and count): what deleting the owner removes.
pub fn every_key_prefix(owner: &str) -> impl Iterator<Item = Vec<u8>> + '_ {
    (0..=5).map(move |tag| tagged(owner, tag))
}

/// A count or version value.
pub fn read_u64(value: Option<&[u8]>) -> u64 {
    value
        .and_then(|v| <[u8; 8]>::try_from(v).ok())
        .map_or(0, u64::from_be_bytes)
}

/// `samples` appended after `before` stored ones, as (first index, block).
pub fn blocks_of(before: u64, samples: &[Sample]) -> impl Iterator<Item = (u64, &[Sample])> {
    samples
        .chunks(BLOCK)
        .enumerate()
        .map(move |(i, chunk)| (before + (i * BLOCK) as u64, chunk))
}

/// Whether a key of a samples tree is a block's (not a count or version).
pub fn is_block_key(key: &[u8]) -> bool {
    key.len()
        .checked_sub(9)
        .is_some_and(|owner_len| key[owner_len] == 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_sort_blocks_in_arrival_order_then_count_then_version() {
        let mut keys = vec![
            version_key("a"),
            count_key("a"),
            block_key("a", 512),
            block_key("a", 0),
            block_key("ab", 0),
        ];
        keys.sort();
        assert_eq!(
            keys,
            vec![
                block_key("a", 0),
                block_key("a", 512),
                count_key("a"),
                version_key("a"),
                block_key("ab", 0),
            ]
        );
        assert!(is_block_key(&block_key("a", 7)) && !is_block_key(&count_key("abcdefghij")));
        assert_eq!(block_first(&block_key("x", 1025)), 1025);
        let samples: Vec<Sample> = (0..1100)
            .map(|i| Sample::at("d", i as f64 / 100.0))
            .collect();
        let blocks: Vec<(u64, usize)> =
            blocks_of(10, &samples).map(|(f, b)| (f, b.len())).collect();
        assert_eq!(blocks, vec![(10, 512), (522, 512), (1034, 76)]);
    }
}
