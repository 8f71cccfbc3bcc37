//! The run digest of CONTRACT.md: SHA-256 over the canonical per-step outcome log. Two runs
//! with the same config and seed give the same digest whatever the transport.

use sha2::{Digest, Sha256};

use crate::mission::Mission;

/// Accumulates the canonical log of a run, step by step.
#[derive(Clone, Default)]
pub struct RunDigest {
    h: Sha256,
    steps: u64,
    /// The bytes absorbed since the last [`RunDigest::take_log`], when kept
    /// ([`RunDigest::keeping_log`]): a checkpoint appends them to the run's digest log, so a
    /// restored run's digest continues as if it had never stopped.
    log: Option<Vec<u8>>,
}

impl RunDigest {
    pub fn new() -> Self {
        Self::default()
    }

    /// A digest that also keeps the bytes it absorbs (for checkpoints).
    pub fn keeping_log() -> Self {
        RunDigest {
            log: Some(Vec::new()),
            ..Self::default()
        }
    }

    /// Is it keeping the bytes it absorbs?
    pub fn keeps_log(&self) -> bool {
        self.log.is_some()
    }

    /// The bytes absorbed since the last call (empty when none are kept).
    pub fn take_log(&mut self) -> Vec<u8> {
        self.log.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// The digest after absorbing `log` over `steps` steps (a checkpoint's), keeping what it
    /// absorbs from here on.
    pub fn from_log(log: &[u8], steps: u64) -> Self {
        let mut h = Sha256::new();
        h.update(log);
        RunDigest {
            h,
            steps,
            log: Some(Vec::new()),
        }
    }

    fn update(&mut self, bytes: &[u8]) {
        self.h.update(bytes);
        if let Some(l) = self.log.as_mut() {
            l.extend_from_slice(bytes);
        }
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
        let mut buf = Vec::with_capacity(13 + 11 * m.snapshot().bodies.len());
        buf.push(b'S');
        buf.extend_from_slice(&mission_index.to_le_bytes());
        buf.extend_from_slice(&m.step().to_le_bytes());
        for (b, a) in m.snapshot().bodies.iter().zip(actions) {
            buf.extend_from_slice(&[
                a.map_or(255, |a| a.index() as u8),
                b.heading.index(),
                b.ended.map_or(0, |o| o.code()),
            ]);
            buf.extend_from_slice(&b.cell.x.to_le_bytes());
            buf.extend_from_slice(&b.cell.y.to_le_bytes());
        }
        self.update(&buf);
        self.steps += 1;
    }

    /// Absorb arbitrary bytes (e.g. the per-seed digests of a multi-seed run, in seed order).
    pub fn absorb_bytes(&mut self, tag: &[u8], bytes: &[u8]) {
        self.update(tag);
        self.update(&(bytes.len() as u64).to_le_bytes());
        self.update(bytes);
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
