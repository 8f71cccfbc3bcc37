//! Which of the run's other bridges are alive: heartbeats that only the run's own bridges can
//! make and that a replay cannot refresh (issue 29).
//!
//! Every bridge puts a [`Heartbeat`] on zenoh every [`BEAT_EVERY`] under `alive/<domain>`,
//! tagged with the run key like every frame. Each beat carries a fresh nonce of its sender's,
//! and, for every other domain, the newest nonce heard from it (its echo). A beat from domain
//! `d` that echoes a nonce this bridge issued at moment `t` proves `d` alive at `t` or later —
//! nobody without the run key can make it, and a replay of an old beat echoes an old nonce. A
//! domain whose newest proof is older than [`LEASE`] is lost, whatever else zenoh carries.
//!
//! zenoh's liveliness tokens did this before, and anyone on the run's zenoh network could hold
//! one: a stranger's `alive/1/x` hid a lost host for ever. What replaces them also covers what
//! the tokens could not see: a bridge frozen with its link open (its session lives, its beats
//! stop).
//!
//! Architecture Invariant: nothing from zenoh moves a domain's proof back in time or forward
//! past the newest nonce its real bridge could have heard; a domain is watched only once one
//! of its beats has proved it alive (before, the world's start barrier and deadline speak for
//! it). The times are on the heart thread's awake clock ([`memas_bus::awake`]), so a bridge that was
//! itself stopped (Ctrl-Z) does not find every other host lost when it continues.

use std::collections::{HashMap, VecDeque};
use std::time::Duration;

use memas_bus::auth::RunKey;
use memas_bus::awake;
use memas_bus::codec::{decode, encode, Header};
use memas_bus::messages::{Heartbeat, Kind, MAX_ECHOES};
use memas_bus::transport::BusError;

/// How often a bridge beats.
pub(super) const BEAT_EVERY: Duration = Duration::from_millis(500);

/// How long a domain may go without a fresh proof before it is lost: zenoh's own default
/// lease, which the tokens' loss was seen within before.
pub(super) const LEASE: Duration = Duration::from_secs(10);

/// The longest heartbeat (with its tag) admitted: anything longer is dropped before its tag
/// is computed.
pub(super) const LONGEST: usize = 2048;

/// The nonces a bridge remembers: every one it issued within a lease, and some.
const REMEMBERED: usize = (LEASE.as_millis() / BEAT_EVERY.as_millis()) as usize + 4;

/// The zenoh key (under the run's namespace) of domain `d`'s heartbeats.
pub(super) fn key(d: usize) -> String {
    format!("alive/{d}")
}

/// A heartbeat from zenoh, admitted: its sender's domain and nonce, and its echo of this
/// bridge's nonce, if it carries one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Beat {
    pub from: usize,
    pub nonce: u64,
    pub seq: u64,
    pub echo: Option<u64>,
}

/// Check a heartbeat that came on zenoh key `zkey` for the bridge of domain `own`: another
/// domain's key, no longer than [`LONGEST`], made with the run key, of this run, of the kind,
/// sent by the key's domain. `Err` is the reason, for the refusals' count.
pub(super) fn admit(
    key: &RunKey,
    run_id: u64,
    own: usize,
    zkey: &str,
    wire: &[u8],
) -> Result<Beat, &'static str> {
    let from: usize = zkey
        .strip_prefix("alive/")
        .and_then(|d| d.parse().ok())
        .ok_or("key")?;
    if from == own {
        return Err("own");
    }
    if wire.len() > LONGEST {
        return Err("too_long");
    }
    let frame = key.open(zkey, wire).map_err(|e| e.reason())?;
    let (h, b): (Header, Heartbeat) = decode(frame).map_err(|e| e.reason())?;
    if h.run_id != run_id {
        return Err("run_id");
    }
    if h.kind != Kind::Heartbeat as u16 {
        return Err("kind");
    }
    if h.sender as usize != from {
        return Err("sender");
    }
    if b.echoes.len() > MAX_ECHOES {
        return Err("echoes");
    }
    let echo = b
        .echoes
        .iter()
        .find(|(d, _)| *d as usize == own)
        .map(|&(_, n)| n);
    Ok(Beat {
        from,
        nonce: b.nonce,
        seq: b.seq,
        echo,
    })
}

/// One bridge's side of the heartbeats: the nonces it issued, the newest proof from each other
/// domain, and the newest nonce of each to echo. Shared by the heart (which beats and
/// judges, on its own thread and awake clock) and zenoh's callback (which hands in beats).
pub(super) struct Beats {
    own: usize,
    /// This session's nonces are `base + index`: unique in the run, since `base` is random.
    base: u64,
    issued: VecDeque<(u64, awake::AwakeInstant)>,
    /// Beats issued so far.
    count: u64,
    /// Each domain's newest proof: the index of the nonce it echoed, and when that was issued.
    proven: HashMap<usize, (u64, awake::AwakeInstant)>,
    /// The nonce and `seq` of the newest beat heard from each domain: the nonce is echoed in
    /// this bridge's beats.
    heard: HashMap<usize, (u64, u64)>,
    last: Option<awake::AwakeInstant>,
}

impl Beats {
    pub fn new(own: usize) -> Result<Beats, BusError> {
        let base = getrandom::u64()
            .map_err(|e| BusError::Config(format!("no random source for heartbeats: {e}")))?;
        Ok(Beats {
            own,
            base,
            issued: VecDeque::with_capacity(REMEMBERED),
            count: 0,
            proven: HashMap::new(),
            heard: HashMap::new(),
            last: None,
        })
    }

    /// Is a beat due (on the heart's thread)?
    pub fn due(&self) -> bool {
        self.last.is_none_or(|t| t.elapsed() >= BEAT_EVERY)
    }

    /// The next beat, tagged, ready for zenoh: a fresh nonce, remembered with the moment it
    /// was issued, and the echoes (on the heart's thread).
    pub fn beat(&mut self, run_key: &RunKey, run_id: u64) -> Result<Vec<u8>, BusError> {
        let now = awake::AwakeInstant::now();
        let nonce = self.base.wrapping_add(self.count);
        self.count += 1;
        if self.issued.len() == REMEMBERED {
            self.issued.pop_front();
        }
        self.issued.push_back((nonce, now));
        self.last = Some(now);
        let mut echoes: Vec<(u32, u64)> = self
            .heard
            .iter()
            .map(|(&d, &(n, _))| (d as u32, n))
            .collect();
        echoes.sort_unstable();
        echoes.truncate(MAX_ECHOES);
        let h = Header::new(run_id, self.own as u32, Kind::Heartbeat as u16, 0, 0);
        let seq = self.count - 1;
        let mut wire = encode(&h, &Heartbeat { nonce, seq, echoes })
            .map_err(|e| BusError::Node(format!("a heartbeat: {e}")))?;
        let tag = run_key.tag(&key(self.own), &wire);
        wire.extend_from_slice(&tag);
        Ok(wire)
    }

    /// An admitted beat came. It proves its domain alive as of the nonce it echoes, if that
    /// nonce is one of ours and no older than the domain's proof in hand. Its own nonce is the
    /// one to echo only if it is the domain's newest beat yet (its `seq` larger): a replayed
    /// beat, older, changes nothing — before the domain's first proof as after it.
    pub fn heard(&mut self, b: Beat) {
        let index = |n: u64| n.wrapping_sub(self.base);
        let fresh = b.echo.and_then(|e| {
            self.issued
                .iter()
                .find(|(n, _)| *n == e)
                .map(|&(n, at)| (index(n), at))
        });
        if let Some((i, at)) = fresh {
            if self.proven.get(&b.from).is_none_or(|&(j, _)| i >= j) {
                self.proven.insert(b.from, (i, at));
            }
        }
        if self.heard.get(&b.from).is_none_or(|&(_, seq)| b.seq > seq) {
            self.heard.insert(b.from, (b.nonce, b.seq));
        }
    }

    /// A domain that proved itself alive once and has not for longer than [`LEASE`], and how
    /// long ago its newest proof was (on the heart's thread).
    pub fn lost(&self) -> Option<(usize, Duration)> {
        self.proven
            .iter()
            .map(|(&d, (_, at))| (d, at.elapsed()))
            .filter(|&(_, e)| e > LEASE)
            .max_by_key(|&(_, e)| e)
    }

    /// The domains that have proved themselves alive.
    #[cfg(test)]
    fn watched(&self) -> Vec<usize> {
        let mut v: Vec<usize> = self.proven.keys().copied().collect();
        v.sort_unstable();
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair() -> (RunKey, Beats, Beats) {
        let k = RunKey::generate().unwrap();
        (k, Beats::new(0).unwrap(), Beats::new(1).unwrap())
    }

    /// Hand `wire`, put by domain `from`, to `to`.
    fn deliver(k: &RunKey, to: &mut Beats, from: usize, wire: &[u8]) -> Result<(), &'static str> {
        let b = admit(k, 7, to.own, &key(from), wire)?;
        to.heard(b);
        Ok(())
    }

    #[test]
    fn a_domain_proves_itself_by_echoing_a_fresh_nonce_and_a_replay_proves_nothing_new() {
        let (k, mut a, mut b) = pair();
        // a beats; b, having heard it, echoes a's nonce: a now watches b
        let a1 = a.beat(&k, 7).unwrap();
        deliver(&k, &mut b, 0, &a1).unwrap();
        assert!(a.watched().is_empty(), "no beat of b yet");
        let b1 = b.beat(&k, 7).unwrap();
        deliver(&k, &mut a, 1, &b1).unwrap();
        assert_eq!(a.watched(), [1]);
        let (i1, _) = a.proven[&1];
        // a beats on; b's beats echo the newer nonce and move the proof forward
        let a2 = a.beat(&k, 7).unwrap();
        deliver(&k, &mut b, 0, &a2).unwrap();
        let b2 = b.beat(&k, 7).unwrap();
        deliver(&k, &mut a, 1, &b2).unwrap();
        let (i2, _) = a.proven[&1];
        assert!(i2 > i1);
        // b's old beat, replayed any number of times: the proof stays, and a keeps echoing
        // b's newest nonce, not the replayed one
        let echoed = a.heard[&1];
        assert_eq!(echoed.1, 1, "b2's seq");
        for _ in 0..100 {
            deliver(&k, &mut a, 1, &b1).unwrap();
        }
        assert_eq!(a.proven[&1].0, i2);
        assert_eq!(a.heard[&1], echoed);
        // a beat that echoes a nonce a never issued (another session's) proves nothing
        let mut other = Beats::new(0).unwrap();
        let o = other.beat(&k, 7).unwrap();
        let mut c = Beats::new(2).unwrap();
        deliver(&k, &mut c, 0, &o).unwrap();
        let c1 = c.beat(&k, 7).unwrap();
        deliver(&k, &mut a, 2, &c1).unwrap();
        assert_eq!(a.watched(), [1], "c echoed a nonce of another session");
    }

    #[test]
    fn before_a_first_proof_a_replayed_beat_does_not_displace_the_newest_nonce_to_echo() {
        // a and b unproven to each other (a split at the start): a stranger who recorded b's
        // beats replays the old ones; a still echoes b's newest, so b's next beat proves a
        let (k, mut a, mut b) = pair();
        let b1 = b.beat(&k, 7).unwrap();
        let b2 = b.beat(&k, 7).unwrap();
        deliver(&k, &mut a, 1, &b2).unwrap();
        let newest = a.heard[&1];
        for _ in 0..100 {
            deliver(&k, &mut a, 1, &b1).unwrap();
        }
        assert_eq!(a.heard[&1], newest);
        let a1 = a.beat(&k, 7).unwrap();
        deliver(&k, &mut b, 0, &a1).unwrap();
        assert_eq!(b.watched(), [0], "a's beat echoed b's newest nonce");
    }

    #[test]
    fn a_domain_silent_past_the_lease_is_lost_whatever_is_replayed() {
        let (k, mut a, mut b) = pair();
        let a1 = a.beat(&k, 7).unwrap();
        deliver(&k, &mut b, 0, &a1).unwrap();
        let b1 = b.beat(&k, 7).unwrap();
        deliver(&k, &mut a, 1, &b1).unwrap();
        assert_eq!(a.lost(), None);
        // the proof's moment, moved back past the lease: b has been silent that long
        let (i, at) = a.proven[&1];
        a.proven
            .insert(1, (i, at - LEASE - Duration::from_millis(1)));
        for (n, at) in a.issued.iter_mut() {
            if n.wrapping_sub(a.base) == i {
                *at = *at - LEASE - Duration::from_millis(1);
            }
        }
        // a replay of b's beat, a forged one and one of another run change nothing
        deliver(&k, &mut a, 1, &b1).unwrap();
        let other = RunKey::generate().unwrap();
        assert_eq!(
            deliver(&other, &mut a, 1, &b1),
            Err("auth"),
            "another key's tag"
        );
        let (d, ago) = a.lost().expect("b is lost");
        assert_eq!(d, 1);
        assert!(ago > LEASE);
    }

    #[test]
    fn what_is_not_a_heartbeat_of_another_domain_of_this_run_is_refused() {
        let (k, mut a, mut b) = pair();
        let b1 = b.beat(&k, 7).unwrap();
        assert_eq!(admit(&k, 7, 1, &key(1), &b1), Err("own"));
        assert_eq!(admit(&k, 8, 0, &key(1), &b1), Err("run_id"));
        assert_eq!(admit(&k, 7, 0, "alive/x", &b1), Err("key"));
        assert_eq!(
            admit(&k, 7, 0, &key(2), &b1),
            Err("auth"),
            "another key name"
        );
        assert_eq!(
            admit(&k, 7, 0, &key(1), &vec![0; LONGEST + 1]),
            Err("too_long")
        );
        let mut flipped = b1.clone();
        flipped[40] ^= 1;
        assert_eq!(admit(&k, 7, 0, &key(1), &flipped), Err("auth"));
        assert!(admit(&k, 7, 0, &key(1), &b1).is_ok());
        // a proof needs a's nonce: b's first beat, before it heard a, echoes nothing
        deliver(&k, &mut a, 1, &b1).unwrap();
        assert!(a.watched().is_empty());
    }
}
