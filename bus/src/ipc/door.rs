//! A process's doorbell (issue 33): one futex word in a small shared-memory file of the run,
//! which every publisher to the process rings, so that a process blocks on one word instead
//! of a WaitSet over a listener per service, and a wake-up costs a `futex` call on each side
//! (none when the reader is not waiting) instead of a datagram, an `epoll_wait`, an `fcntl` per
//! ready descriptor and the drains of every listener that fired.
//!
//! The file, `/dev/shm/<run prefix>memas_door_<reader>`, is owner-only and holds:
//! - a header: a magic number, the layout's version, the number of slots ([`Topic::slot`]);
//! - `seq`, the word waited on, advanced by every ring, and `waiters`, how many wait on it;
//! - the mask of the slots the reader subscribes to (a ring of another slot is dropped, so a
//!   broadcast wakes only its readers);
//! - the slots rung since the reader last took them, so that it drains only what was rung.
//!
//! A reader creates its door or takes over the one a crashed process of its place left (the
//! same file, so that the publishers' mappings stay good); the run's launcher removes the files
//! with the run's others. What a same-user stranger can do to a door (its threat model,
//! docs/reliability.md) is ring it or clear it: a spurious wake, or a ring lost until the
//! reader's next tick, which drains every service. Nothing read from the file is trusted
//! beyond that: its header is checked when it is opened, and a slot past the mask is ignored.
//!
//! Architecture Invariant: this module is the only place the doorbell's memory is touched;
//! every `unsafe` block of the doorbell is here, each with its reason.

use std::ffi::CString;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use crate::topic::{Reader, Topic};
use crate::transport::BusError;

const MAGIC: u32 = u32::from_le_bytes(*b"MDOR");
const VERSION: u32 = 1;
/// The header's words: magic, version, slots, seq, waiters (then padding to 64 bytes).
const HEADER: usize = 64;
const SEQ: usize = 12;
const WAITERS: usize = 16;

/// A door's length for `slots` slots: the header, the mask and the rung slots.
fn door_len(slots: usize) -> usize {
    HEADER + 2 * 8 * slots.div_ceil(64)
}

/// The file of `reader`'s door in the run of iceoryx2 prefix `prefix`.
pub fn door_path(prefix: &str, reader: Reader) -> PathBuf {
    let who = match reader {
        Reader::World => "world".to_string(),
        Reader::Agent(i) => format!("agent_{i}"),
    };
    PathBuf::from(format!("/dev/shm/{prefix}memas_door_{who}"))
}

/// A shared mapping of a door file, unmapped when dropped.
struct Mapping {
    base: *mut u8,
    len: usize,
    words: usize,
}

// SAFETY: the mapping is only reached through atomics (below), which may be shared between
// threads; the pointer is owned by this value alone.
unsafe impl Send for Mapping {}

impl Mapping {
    /// Map `path` (`create`: made owner-only if absent) for `slots` slots; an existing file must
    /// be a regular file of this user, owner-only, of the length `slots` gives.
    fn map(path: &Path, slots: usize, create: bool) -> Result<Mapping, String> {
        let len = door_len(slots);
        let c = CString::new(path.as_os_str().as_bytes()).map_err(|e| e.to_string())?;
        let flags = libc::O_RDWR
            | libc::O_NOFOLLOW
            | libc::O_CLOEXEC
            | if create { libc::O_CREAT } else { 0 };
        // SAFETY: `c` is a NUL-terminated path; the descriptor is closed below on every path.
        let fd = unsafe { libc::open(c.as_ptr(), flags, 0o600 as libc::c_uint) };
        if fd < 0 {
            return Err(std::io::Error::last_os_error().to_string());
        }
        let close = |e: String| {
            // SAFETY: `fd` is open and closed once.
            unsafe { libc::close(fd) };
            Err(e)
        };
        // SAFETY: `st` is written by fstat before it is read.
        let mut st: libc::stat = unsafe { std::mem::zeroed() };
        if unsafe { libc::fstat(fd, &mut st) } != 0 {
            return close(std::io::Error::last_os_error().to_string());
        }
        // SAFETY: geteuid has no preconditions.
        let me = unsafe { libc::geteuid() };
        if st.st_mode & libc::S_IFMT != libc::S_IFREG || st.st_uid != me {
            return close("not a regular file of this user".into());
        }
        if st.st_mode & 0o077 != 0 {
            return close(format!("mode {:o}, not owner-only", st.st_mode & 0o777));
        }
        // a umask without the owner's write bit must not leave the door unringable
        // SAFETY: `fd` is open; fchmod changes only its file's mode.
        if create && st.st_mode & 0o600 != 0o600 && unsafe { libc::fchmod(fd, 0o600) } != 0 {
            return close(std::io::Error::last_os_error().to_string());
        }
        if create && st.st_size as usize != len {
            // SAFETY: `fd` is open for writing.
            if unsafe { libc::ftruncate(fd, len as libc::off_t) } != 0 {
                return close(std::io::Error::last_os_error().to_string());
            }
        } else if st.st_size as usize != len {
            return close(format!("{} bytes, not {len}", st.st_size));
        }
        // SAFETY: a fresh shared mapping of `len` bytes of a file at least that long; the
        // kernel chooses the address. A same-user stranger who shortens the file later makes
        // an access fault (SIGBUS), as with iceoryx2's own segments: its threat model allows
        // it to kill the process anyway.
        let base = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                fd,
                0,
            )
        };
        // SAFETY: the mapping keeps the file; the descriptor is no longer needed.
        unsafe { libc::close(fd) };
        if base == libc::MAP_FAILED {
            return Err(std::io::Error::last_os_error().to_string());
        }
        Ok(Mapping {
            base: base.cast(),
            len,
            words: slots.div_ceil(64),
        })
    }

    fn u32_at(&self, offset: usize) -> &AtomicU32 {
        assert!(offset + 4 <= HEADER);
        // SAFETY: the offset is within the header of a live mapping, 4-aligned (the mapping is
        // page-aligned); shared memory is only ever accessed through atomics.
        unsafe { &*self.base.add(offset).cast::<AtomicU32>() }
    }

    /// Word `i` past the header: the mask's words, then the rung slots' words.
    fn word(&self, i: usize) -> &AtomicU64 {
        assert!(i < 2 * self.words);
        // SAFETY: the mapping's length counts `words` words twice past the header, so word `i`
        // lies within it, 8-aligned (the mapping is page-aligned and the header 64 bytes);
        // shared memory is only ever accessed through atomics.
        unsafe { &*self.base.add(HEADER + 8 * i).cast::<AtomicU64>() }
    }

    fn mask(&self, w: usize) -> &AtomicU64 {
        self.word(w)
    }

    fn rung(&self, w: usize) -> &AtomicU64 {
        self.word(self.words + w)
    }

    /// Whether the header is a finished door's for `slots` slots (its reader writes the magic
    /// number last).
    fn header_is(&self, slots: usize) -> bool {
        self.u32_at(0).load(Ordering::SeqCst) == MAGIC
            && self.u32_at(4).load(Ordering::SeqCst) == VERSION
            && self.u32_at(8).load(Ordering::SeqCst) == slots as u32
    }

    fn seq(&self) -> &AtomicU32 {
        self.u32_at(SEQ)
    }

    fn waiters(&self) -> &AtomicU32 {
        self.u32_at(WAITERS)
    }
}

impl Drop for Mapping {
    fn drop(&mut self) {
        // SAFETY: `base` and `len` are those of this value's mapping, unmapped once; no
        // reference into it outlives `self` (they borrow it).
        unsafe { libc::munmap(self.base.cast(), self.len) };
    }
}

/// `futex(FUTEX_WAIT)` on `word` while it holds `expected`, for at most `timeout` (shared: the
/// word is in a file's mapping, so the kernel keys it by the file, across processes).
fn futex_wait(word: &AtomicU32, expected: u32, timeout: Duration) {
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: `word` is a live, aligned 32-bit word; the kernel only reads it and `ts`. Its
    // results (woken, EAGAIN: the word moved, ETIMEDOUT, EINTR) all mean "look again".
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAIT,
            expected,
            &ts as *const libc::timespec,
        );
    }
}

/// `futex(FUTEX_WAKE)` of every waiter on `word`.
fn futex_wake(word: &AtomicU32) {
    // SAFETY: `word` is a live, aligned 32-bit word; a wake reads nothing else.
    unsafe {
        libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAKE, i32::MAX);
    }
}

/// A reader's own door.
pub struct Door {
    map: Mapping,
    path: PathBuf,
    /// The reader's own copy of its mask: a slot rung past it (a stranger's bit) is dropped.
    mask: Vec<u64>,
    /// The run's number of slots, in the header.
    slots: usize,
    /// The words holding the slots of quiet services ([`Topic::may_be_quiet`]), taken once
    /// more after the others ([`Door::take`]).
    quiet_words: Vec<usize>,
}

impl Door {
    /// Create (or take over) the door of `reader` for a run with `agents` agents, ringable on
    /// the slots of `topics` only.
    pub fn create(
        prefix: &str,
        reader: Reader,
        agents: usize,
        topics: &[Topic],
    ) -> Result<Door, BusError> {
        let path = door_path(prefix, reader);
        let slots = Topic::slots(agents);
        let map = Mapping::map(&path, slots, true)
            .map_err(|e| BusError::Ipc(format!("door {}: {e}", path.display())))?;
        let mut mask = vec![0u64; map.words];
        for s in topics.iter().filter_map(|t| t.slot(agents)) {
            mask[s / 64] |= 1 << (s % 64);
        }
        for (w, bits) in mask.iter().enumerate() {
            map.mask(w).store(*bits, Ordering::SeqCst);
            map.rung(w).store(0, Ordering::SeqCst);
        }
        // a crashed process of this place may have left itself counted as waiting
        map.waiters().store(0, Ordering::SeqCst);
        map.u32_at(8).store(slots as u32, Ordering::SeqCst);
        map.u32_at(4).store(VERSION, Ordering::SeqCst);
        map.u32_at(0).store(MAGIC, Ordering::SeqCst);
        let mut quiet_words: Vec<usize> = topics
            .iter()
            .filter(|t| t.may_be_quiet())
            .filter_map(|t| t.slot(agents))
            .map(|s| s / 64)
            .collect();
        quiet_words.sort_unstable();
        quiet_words.dedup();
        Ok(Door {
            map,
            path,
            mask,
            slots,
            quiet_words,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Block until the door is rung or `timeout` passes (not at all if something was rung since
    /// the slots were last taken, or `timeout` is zero); then put the slots rung into `rung`
    /// (cleared first). A return with `rung` empty is a timeout, a signal or a stranger's ring.
    ///
    /// With a `spin`, the reader first watches the word for that long (at most `timeout`)
    /// before it counts itself as waiting: a ring within the spin costs neither side a system
    /// call, for a publisher wakes only a counted waiter (issue 33 item 4; it needs a core to
    /// spin on: docs/results/doorbell.md). The reader is counted only while it may block, so
    /// that no publisher makes a `FUTEX_WAKE` for a reader that is not going to sleep.
    pub fn wait(&self, timeout: Duration, spin: Duration, rung: &mut Vec<usize>) {
        let m = &self.map;
        let seen = m.seq().load(Ordering::SeqCst);
        if !timeout.is_zero() && !self.pending() && !self.spun_into_a_ring(seen, spin, timeout) {
            // counted first, then the word read and the slots looked at: a ring after the
            // count wakes the futex or moves the word; one before it shows in the slots
            let t0 = Instant::now();
            let _ = m
                .waiters()
                .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |w| {
                    Some(w.saturating_add(1))
                });
            let seen = m.seq().load(Ordering::SeqCst);
            if !self.pending() {
                // the spin counts against the timeout
                futex_wait(
                    m.seq(),
                    seen,
                    timeout.saturating_sub(t0.elapsed().min(spin)),
                );
            }
            // saturating: a stranger's reset of the count must not make it wrap
            let _ = m
                .waiters()
                .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |w| {
                    Some(w.saturating_sub(1))
                });
        }
        self.take(rung);
    }

    /// Watch the word for at most `spin` (and `timeout`) while it holds `seen`: true if a ring
    /// moved it, and the reader need not count itself as waiting at all.
    fn spun_into_a_ring(&self, seen: u32, spin: Duration, timeout: Duration) -> bool {
        if spin.is_zero() {
            return false;
        }
        let until = Instant::now() + spin.min(timeout);
        while Instant::now() < until {
            if self.map.seq().load(Ordering::SeqCst) != seen {
                return true;
            }
            std::hint::spin_loop();
        }
        false
    }

    /// Write the reader's mask and header back into its door, as [`Door::create`] left them: a
    /// stranger who cleared them would otherwise drop every ring for good (called at each full
    /// drain, so that such a clear costs a tick at most).
    pub fn restore(&self) {
        let m = &self.map;
        for (w, bits) in self.mask.iter().enumerate() {
            if m.mask(w).load(Ordering::Relaxed) != *bits {
                m.mask(w).store(*bits, Ordering::SeqCst);
            }
        }
        if !m.header_is(self.slots) {
            m.u32_at(8).store(self.slots as u32, Ordering::SeqCst);
            m.u32_at(4).store(VERSION, Ordering::SeqCst);
            m.u32_at(0).store(MAGIC, Ordering::SeqCst);
        }
    }

    /// Whether a slot was rung or marked since the last take.
    fn pending(&self) -> bool {
        let m = &self.map;
        (0..m.words).any(|w| m.rung(w).load(Ordering::SeqCst) != 0)
    }

    /// The slots rung since the last take, into `rung` (cleared first), in slot order.
    ///
    /// The words are taken one after another, so a quiet frame marked before a ring taken here
    /// may have been marked after its own word was taken: its words are taken once more at the
    /// end, after every ring this take saw, so that the quiet frame is drained in the same wake
    /// as the frame it comes before.
    pub fn take(&self, rung: &mut Vec<usize>) {
        rung.clear();
        let m = &self.map;
        let mut push = |w: usize, mut bits: u64| {
            while bits != 0 {
                rung.push(w * 64 + bits.trailing_zeros() as usize);
                bits &= bits - 1;
            }
        };
        // every word, then the quiet slots' words again; a bit past the reader's own mask is
        // a stranger's: dropped
        for w in (0..m.words).chain(self.quiet_words.iter().copied()) {
            push(w, m.rung(w).swap(0, Ordering::SeqCst) & self.mask[w]);
        }
        rung.sort_unstable();
        rung.dedup();
    }
}

/// Clear every slot rung or marked on `reader`'s door in the run of prefix `prefix`, as a
/// same-user stranger can (fault tests: a quiet frame whose mark is lost); false if there is
/// no door to clear.
#[cfg(feature = "faults")]
pub fn clear(prefix: &str, reader: Reader, agents: usize) -> bool {
    let slots = Topic::slots(agents);
    match Mapping::map(&door_path(prefix, reader), slots, false) {
        Ok(m) => {
            for w in 0..m.words {
                m.rung(w).store(0, Ordering::SeqCst);
            }
            true
        }
        Err(_) => false,
    }
}

/// The doors a process rings, opened when first rung (a reader may not be up yet: then the
/// open is tried again at most every [`RETRY`]).
pub struct Bells {
    prefix: String,
    agents: usize,
    /// Each reader's door, by [`Reader::index`].
    doors: Vec<Bell>,
}

enum Bell {
    Untried,
    Missing(Instant),
    Open(Mapping),
}

/// How often a door that could not be opened is tried again.
pub const RETRY: Duration = Duration::from_millis(10);

impl Bells {
    pub fn new(prefix: &str, agents: usize) -> Bells {
        Bells {
            prefix: prefix.to_string(),
            agents,
            doors: (0..=agents).map(|_| Bell::Untried).collect(),
        }
    }

    /// Ring the door of every reader of `t` that subscribes to it.
    pub fn ring(&mut self, t: Topic) {
        self.ring_as(t, true)
    }

    /// Mark `t` rung on its readers' doors without waking them (a quiet frame,
    /// `Outbox::send_quiet`): the reader drains it at its next wake, which the frame its sender
    /// sends next is sure to give it, and does not block while it is marked.
    pub fn mark(&mut self, t: Topic) {
        self.ring_as(t, false)
    }

    fn ring_as(&mut self, t: Topic, wake: bool) {
        let Some(slot) = t.slot(self.agents) else {
            return;
        };
        let (w, bit) = (slot / 64, 1u64 << (slot % 64));
        for reader in t.readers(self.agents) {
            let bell = &mut self.doors[reader.index()];
            let try_open = match bell {
                Bell::Open(_) => false,
                Bell::Untried => true,
                Bell::Missing(since) => since.elapsed() >= RETRY,
            };
            if try_open {
                let slots = Topic::slots(self.agents);
                *bell = match Mapping::map(&door_path(&self.prefix, reader), slots, false) {
                    Ok(m) if m.header_is(slots) => Bell::Open(m),
                    _ => Bell::Missing(Instant::now()),
                };
            }
            let Bell::Open(m) = bell else { continue };
            if m.mask(w).load(Ordering::Relaxed) & bit == 0 {
                continue;
            }
            m.rung(w).fetch_or(bit, Ordering::SeqCst);
            if !wake {
                continue;
            }
            m.seq().fetch_add(1, Ordering::SeqCst);
            if m.waiters().load(Ordering::SeqCst) > 0 {
                futex_wake(m.seq());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prefix() -> String {
        format!("iox2_doortest{}_", std::process::id())
    }

    /// Removes a test's door file however the test ends.
    struct Removed(PathBuf);

    impl Drop for Removed {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }

    #[test]
    fn a_ring_wakes_the_reader_with_its_slot_and_a_topic_it_does_not_read_rings_nothing() {
        let p = prefix();
        let door = Door::create(&p, Reader::World, 4, &[Topic::Act(2), Topic::Reports]).unwrap();
        let _removed = Removed(door.path().to_path_buf());
        let mut bells = Bells::new(&p, 4);
        let mut rung = Vec::new();
        // nothing rung: the wait times out
        let t0 = Instant::now();
        door.wait(Duration::from_millis(20), Duration::ZERO, &mut rung);
        assert!(rung.is_empty() && t0.elapsed() >= Duration::from_millis(15));
        // the world does not read the control service: ringing it leaves the door quiet
        bells.ring(Topic::Control);
        bells.ring(Topic::Act(2));
        door.wait(Duration::from_secs(5), Duration::ZERO, &mut rung);
        assert_eq!(rung, vec![Topic::Act(2).slot(4).unwrap()]);
        // a ring from another thread wakes a blocked wait at once
        let p2 = p.clone();
        let ringer = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(30));
            Bells::new(&p2, 4).ring(Topic::Reports);
        });
        let t0 = Instant::now();
        door.wait(Duration::from_secs(5), Duration::ZERO, &mut rung);
        ringer.join().unwrap();
        assert_eq!(rung, vec![Topic::Reports.slot(4).unwrap()]);
        assert!(t0.elapsed() < Duration::from_secs(4));
        // a quiet frame is marked, not rung: the next wait does not block, and takes it
        bells.mark(Topic::Reports);
        let t0 = Instant::now();
        door.wait(Duration::from_secs(5), Duration::ZERO, &mut rung);
        assert_eq!(rung, vec![Topic::Reports.slot(4).unwrap()]);
        assert!(t0.elapsed() < Duration::from_secs(4));
    }

    #[test]
    fn a_bit_rung_past_the_readers_mask_is_dropped() {
        let p = prefix() + "m_";
        let door = Door::create(&p, Reader::Agent(1), 4, &[Topic::Obs(1)]).unwrap();
        let _removed = Removed(door.path().to_path_buf());
        // a stranger sets every bit of every rung word, the last slot's word past the slots
        let m = Mapping::map(door.path(), Topic::slots(4), false).unwrap();
        for w in 0..m.words {
            m.rung(w).store(u64::MAX, Ordering::SeqCst);
        }
        let mut rung = Vec::new();
        door.wait(Duration::from_secs(5), Duration::ZERO, &mut rung);
        assert_eq!(rung, vec![Topic::Obs(1).slot(4).unwrap()]);
    }

    #[test]
    fn a_mask_a_stranger_cleared_drops_rings_until_the_reader_restores_it() {
        let p = prefix() + "r_";
        let door = Door::create(&p, Reader::Agent(2), 4, &[Topic::Obs(2)]).unwrap();
        let _removed = Removed(door.path().to_path_buf());
        let m = Mapping::map(door.path(), Topic::slots(4), false).unwrap();
        for w in 0..m.words {
            m.mask(w).store(0, Ordering::SeqCst);
        }
        let mut bells = Bells::new(&p, 4);
        let mut rung = Vec::new();
        bells.ring(Topic::Obs(2));
        door.wait(Duration::from_millis(20), Duration::ZERO, &mut rung);
        assert!(rung.is_empty(), "a cleared mask drops the ring");
        m.u32_at(0).store(0, Ordering::SeqCst);
        door.restore();
        assert!(m.header_is(Topic::slots(4)));
        // a publisher that found no finished header tries again after RETRY
        std::thread::sleep(RETRY);
        bells.ring(Topic::Obs(2));
        door.wait(Duration::from_secs(5), Duration::ZERO, &mut rung);
        assert_eq!(rung, vec![Topic::Obs(2).slot(4).unwrap()]);
    }

    #[test]
    fn a_ring_within_the_spin_is_taken_with_the_reader_not_counted_as_waiting() {
        let p = prefix() + "s_";
        let door = Door::create(&p, Reader::World, 4, &[Topic::Act(0)]).unwrap();
        let _removed = Removed(door.path().to_path_buf());
        let path = door.path().to_path_buf();
        let ringer = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(50));
            let m = Mapping::map(&path, Topic::slots(4), false).unwrap();
            // the reader spins (for 3 s): not counted, so the ring makes no FUTEX_WAKE
            let counted = m.waiters().load(Ordering::SeqCst);
            Bells::new(&p, 4).ring(Topic::Act(0));
            counted
        });
        let t0 = Instant::now();
        let mut rung = Vec::new();
        door.wait(Duration::from_secs(10), Duration::from_secs(3), &mut rung);
        assert_eq!(ringer.join().unwrap(), 0);
        assert_eq!(rung, vec![Topic::Act(0).slot(4).unwrap()]);
        assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
    }

    #[test]
    fn a_door_of_another_length_or_open_to_others_is_refused() {
        let p = prefix() + "x_";
        let path = door_path(&p, Reader::Agent(0));
        std::fs::write(&path, [0u8; 7]).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        let _removed = Removed(path.clone());
        let e = Mapping::map(&path, Topic::slots(4), false).err().unwrap();
        assert!(e.contains("7 bytes"), "{e}");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = Mapping::map(&path, Topic::slots(4), true).err().unwrap();
        assert!(e.contains("owner-only"), "{e}");
    }
}
