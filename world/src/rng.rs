//! Named random streams (DESIGN.md invariant 3): every stream is derived from the root seed,
//! a role, an id and a stream name by SHA-256, so no two consumers ever share random state and
//! adding a stream never shifts another.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sha2::{Digest, Sha256};

/// The generator behind every stream: seedable, portable, serialisable (checkpoints).
pub type StreamRng = ChaCha8Rng;

/// Derive the stream `name` of agent `(role, id)` from the run's root seed.
///
/// Derivation (version 1): `ChaCha8(SHA-256("memas-p/rng/v1" ‖ root_le ‖ role ‖ 0 ‖ id_le ‖ name))`.
pub fn stream(root: u64, role: &str, id: u64, name: &str) -> StreamRng {
    let mut h = Sha256::new();
    h.update(b"memas-p/rng/v1");
    h.update(root.to_le_bytes());
    h.update(role.as_bytes());
    h.update([0u8]);
    h.update(id.to_le_bytes());
    h.update(name.as_bytes());
    let seed: [u8; 32] = h.finalize().into();
    StreamRng::from_seed(seed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = stream(7, "navigator", 0, "policy").random();
        let b: u64 = stream(7, "navigator", 0, "policy").random();
        let c: u64 = stream(7, "navigator", 1, "policy").random();
        let d: u64 = stream(7, "navigator", 0, "variation").random();
        let e: u64 = stream(8, "navigator", 0, "policy").random();
        assert_eq!(a, b);
        assert!(a != c && a != d && a != e && c != d);
    }
}
