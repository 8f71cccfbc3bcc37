//! Who is heard in a run (issue 16; docs/reliability.md, "Threat model"). The launcher draws
//! one secret [`RunKey`] per run from the operating system and hands it to each of its
//! children on standard input — never in a file, an argument or the environment, which other
//! processes of the same user can read. Every frame a member publishes over iceoryx2 carries
//! a tag: HMAC-SHA-256 of the service name and the whole frame under the run key, truncated
//! to [`TAG_LEN`] bytes. A receiver drops a frame whose tag does not verify before anything
//! else reads it, so a process without the key — though it has the run's iceoryx2 config and
//! can open every service — cannot make a frame that any process of the run acts on, and a
//! genuine frame copied onto another service fails too (the service is under the tag).
//!
//! What the tag does not stop: a genuine frame replayed on its own service. The admission
//! checks after it (run, sender, kind, mission and step, duplicates) do.

use hmac::{Hmac, Mac};
use sha2::Sha256;
use std::io::Read;

/// Bytes of the tag after every frame on the wire.
pub const TAG_LEN: usize = 16;
/// Bytes of a run key.
pub const KEY_LEN: usize = 32;

/// A run's secret, and the MAC keyed with it once (every tag starts from a copy, so no frame
/// pays for the key schedule). Its `Debug` does not show it.
#[derive(Clone)]
pub struct RunKey {
    key: [u8; KEY_LEN],
    keyed: HmacSha256,
}

impl PartialEq for RunKey {
    fn eq(&self, o: &Self) -> bool {
        self.key == o.key
    }
}

impl Eq for RunKey {}

impl std::fmt::Debug for RunKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RunKey(…)")
    }
}

/// Why a frame was not admitted by its tag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AuthError {
    /// Shorter than a tag.
    Short,
    /// The tag does not verify: not from a process of this run, or changed on the way.
    Tag,
}

impl AuthError {
    /// The name in the per-service rejection counters.
    pub fn reason(self) -> &'static str {
        match self {
            AuthError::Short => "auth_short",
            AuthError::Tag => "auth",
        }
    }
}

type HmacSha256 = Hmac<Sha256>;

impl RunKey {
    fn of(key: [u8; KEY_LEN]) -> RunKey {
        RunKey {
            key,
            keyed: HmacSha256::new_from_slice(&key).expect("HMAC takes a key of any length"),
        }
    }

    /// A fresh key from the operating system's random source.
    pub fn generate() -> Result<RunKey, String> {
        let mut k = [0u8; KEY_LEN];
        getrandom::fill(&mut k).map_err(|e| format!("no random source for the run key: {e}"))?;
        Ok(RunKey::of(k))
    }

    /// The key as 64 lowercase hex digits (what a child reads on standard input).
    pub fn to_hex(&self) -> String {
        self.key.iter().map(|b| format!("{b:02x}")).collect()
    }

    pub fn from_hex(s: &str) -> Result<RunKey, String> {
        let s = s.trim();
        if s.len() != 2 * KEY_LEN || !s.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(format!("a run key is {} hex digits", 2 * KEY_LEN));
        }
        let mut k = [0u8; KEY_LEN];
        for (i, b) in k.iter_mut().enumerate() {
            *b = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).expect("checked hex digits");
        }
        Ok(RunKey::of(k))
    }

    /// Read the key from `r` (a child's standard input): one line of hex digits, then the
    /// end of the input.
    pub fn read_from(mut r: impl Read) -> Result<RunKey, String> {
        let mut buf = Vec::new();
        r.by_ref()
            .take(4 * KEY_LEN as u64)
            .read_to_end(&mut buf)
            .map_err(|e| format!("reading the run key from standard input: {e}"))?;
        let text = std::str::from_utf8(&buf).map_err(|_| "the run key is not text".to_string())?;
        if text.trim().is_empty() {
            return Err(
                "no run key on standard input (the run's processes are started by \
                        `memas launch`, which hands them the key)"
                    .into(),
            );
        }
        RunKey::from_hex(text)
    }

    fn mac(&self, service: &str, frame: &[u8]) -> HmacSha256 {
        let mut m = self.keyed.clone();
        // the name's length first, so that no name and frame run into another pair
        m.update(&(service.len() as u32).to_le_bytes());
        m.update(service.as_bytes());
        m.update(frame);
        m
    }

    /// The tag of `frame` on `service`.
    pub fn tag(&self, service: &str, frame: &[u8]) -> [u8; TAG_LEN] {
        let full = self.mac(service, frame).finalize().into_bytes();
        let mut t = [0u8; TAG_LEN];
        t.copy_from_slice(&full[..TAG_LEN]);
        t
    }

    /// `wire` made the wire form of `frame` on `service`: the frame, then its tag — the one
    /// place a frame is sealed ([`RunKey::open`] is its inverse). `wire` is cleared first, and
    /// keeps its capacity.
    pub fn seal_into(&self, service: &str, frame: &[u8], wire: &mut Vec<u8>) {
        wire.clear();
        wire.reserve(frame.len() + TAG_LEN);
        wire.extend_from_slice(frame);
        wire.extend_from_slice(&self.tag(service, frame));
    }

    /// The frame of `wire` (a frame and its tag) received on `service`, if its tag verifies
    /// (in constant time).
    pub fn open<'a>(&self, service: &str, wire: &'a [u8]) -> Result<&'a [u8], AuthError> {
        let (frame, tag) = split(wire).ok_or(AuthError::Short)?;
        self.mac(service, frame)
            .verify_truncated_left(tag)
            .map(|()| frame)
            .map_err(|_| AuthError::Tag)
    }
}

/// A frame and its tag, without checking the tag: for inspectors, which hold no key and act
/// on nothing they read (docs/reliability.md says what they may be shown).
pub fn split(wire: &[u8]) -> Option<(&[u8], &[u8])> {
    wire.len().checked_sub(TAG_LEN).map(|n| wire.split_at(n))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn wire(k: &RunKey, service: &str, frame: &[u8]) -> Vec<u8> {
        let mut w = Vec::new();
        k.seal_into(service, frame, &mut w);
        w
    }

    #[test]
    fn a_members_frame_opens_and_nothing_else_does() {
        let k = RunKey::generate().unwrap();
        let w = wire(&k, "sim/agent/0/act", b"frame");
        assert_eq!(k.open("sim/agent/0/act", &w), Ok(&b"frame"[..]));
        // another service, another key, a changed byte, a cut tag
        assert_eq!(k.open("sim/agent/1/act", &w), Err(AuthError::Tag));
        let other = RunKey::generate().unwrap();
        assert_ne!(other, k);
        assert_eq!(other.open("sim/agent/0/act", &w), Err(AuthError::Tag));
        let mut f = w.clone();
        f[0] ^= 1;
        assert_eq!(k.open("sim/agent/0/act", &f), Err(AuthError::Tag));
        assert_eq!(k.open("sim/agent/0/act", &w[1..]), Err(AuthError::Tag));
        assert_eq!(k.open("x", &w[..TAG_LEN - 1]), Err(AuthError::Short));
        // the name's length is under the tag: "ab" + "c…" is not "a" + "bc…"
        let w = wire(&k, "ab", b"cd");
        assert_eq!(
            k.open("a", &[b"bcd".as_slice(), &w[2..]].concat()),
            Err(AuthError::Tag)
        );
    }

    #[test]
    fn the_key_travels_as_hex_and_is_never_printed() {
        let k = RunKey::generate().unwrap();
        let hex = k.to_hex();
        assert_eq!(hex.len(), 64);
        assert_eq!(RunKey::read_from(format!("{hex}\n").as_bytes()).unwrap(), k);
        assert!(!format!("{k:?}").contains(&hex[..8]));
        assert!(RunKey::read_from(&b""[..])
            .unwrap_err()
            .contains("memas launch"));
        assert!(RunKey::from_hex(&hex[1..]).is_err());
        assert!(RunKey::from_hex(&format!("{}zz", &hex[2..])).is_err());
    }

    proptest! {
        /// Any change of a tagged frame — one bit anywhere, in the frame or the tag — is
        /// refused.
        #[test]
        fn one_flipped_bit_anywhere_is_refused(
            frame in proptest::collection::vec(any::<u8>(), 0..300),
            bit in any::<proptest::sample::Index>(),
        ) {
            let k = RunKey::from_hex(&"5a".repeat(KEY_LEN)).unwrap();
            let mut w = wire(&k, "sim/reports", &frame);
            let b = bit.index(w.len() * 8);
            w[b / 8] ^= 1 << (b % 8);
            prop_assert_eq!(k.open("sim/reports", &w), Err(AuthError::Tag));
        }
    }
}
