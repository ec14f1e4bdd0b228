//! One root seed drives everything. Each consumer (a world, the networks, the replay
//! buffer, the evaluation set) draws its own independent stream, named, so adding a
//! consumer never shifts the numbers another one sees.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The random generator used everywhere in the project.
pub type Rng = ChaCha8Rng;

/// Well-known stream names.
pub mod stream {
    /// Target sampling and noise of training world `i` (index passed separately).
    pub const WORLD: &str = "world";
    /// Network initialisation.
    pub const NETS: &str = "nets";
    /// Replay sampling and policy noise.
    pub const AGENT: &str = "agent";
    /// The held-out evaluation target set.
    pub const EVAL: &str = "eval";
}

/// SplitMix64 finaliser: a bijective mix with good avalanche.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Derive the seed of stream `name`, index `index`, from `root`.
pub fn derive(root: u64, name: &str, index: u64) -> u64 {
    // FNV-1a over the name keeps names stable across builds (no std hasher).
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    mix(mix(root ^ h).wrapping_add(index))
}

/// A generator for stream `name`, index `index`, of `root`.
pub fn rng(root: u64, name: &str, index: u64) -> Rng {
    Rng::seed_from_u64(derive(root, name, index))
}

/// The seed of held-out evaluation episode `k` of the set rooted at `eval_seed`: the same
/// brick pose for `eval`, `render` and the evaluations during training.
pub fn episode_seed(eval_seed: u64, k: usize) -> u64 {
    derive(eval_seed, stream::EVAL, k as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_by_name_and_index_and_repeat_exactly() {
        assert_eq!(derive(7, "world", 3), derive(7, "world", 3));
        assert_ne!(derive(7, "world", 3), derive(7, "world", 4));
        assert_ne!(derive(7, "world", 3), derive(7, "eval", 3));
        assert_ne!(derive(7, "world", 3), derive(8, "world", 3));
    }
}
