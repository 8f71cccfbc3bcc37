//! The run digest of CONTRACT.md: SHA-256 over the canonical per-step outcome log. Two runs
//! with the same config and seed give the same digest whatever the transport.

use sha2::{Digest, Sha256};

use crate::mission::Mission;

/// Accumulates the canonical log of a run, step by step.
#[derive(Clone, Default)]
pub struct RunDigest {
    h: Sha256,
    steps: u64,
}

impl RunDigest {
    pub fn new() -> Self {
        Self::default()
    }

    /// Absorb one closed step of mission `mission_index`: for every body, the action applied
    /// (255 = none), its cell, heading and end code (0 = active). `actions` is what
    /// [`Mission::take_step_actions`] returned for the step.
    pub fn absorb_step(
        &mut self,
        mission_index: u64,
        m: &Mission,
        actions: &[Option<crate::geom::Action>],
    ) {
        self.h.update(b"S");
        self.h.update(mission_index.to_le_bytes());
        self.h.update(m.step().to_le_bytes());
        for (b, a) in m.snapshot().bodies.iter().zip(actions) {
            self.h.update([
                a.map_or(255, |a| a.index() as u8),
                b.heading.index(),
                b.ended.map_or(0, |o| o.code()),
            ]);
            self.h.update(b.cell.x.to_le_bytes());
            self.h.update(b.cell.y.to_le_bytes());
        }
        self.steps += 1;
    }

    /// Absorb arbitrary bytes (e.g. the per-seed digests of a multi-seed run, in seed order).
    pub fn absorb_bytes(&mut self, tag: &[u8], bytes: &[u8]) {
        self.h.update(tag);
        self.h.update((bytes.len() as u64).to_le_bytes());
        self.h.update(bytes);
    }

    /// Steps absorbed so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The hex digest.
    pub fn finish_hex(self) -> String {
        hex(&self.h.finalize())
    }
}

/// Lower-case hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}
