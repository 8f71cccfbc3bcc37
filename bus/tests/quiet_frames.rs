//! Quiet frames over iceoryx2 (docs/protocol.md, "Quiet frames"): a frame published without a
//! notification is taken at the reader's next wake, whichever service woke it, before the
//! frame that woke it; with nothing after it, at the reader's next tick.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use memas_bus::auth::RunKey;
use memas_bus::ipc::{prefix_of, set_prefix, Config, IpcTransport, Membership};
use memas_bus::topic::Reader as Place;
use memas_bus::{LoopTiming, Node, Outbox, Topic, Transport};

/// Sends its frames once the reader is subscribed, then waits for the reader to finish (a
/// publisher that went away could take its samples with it).
struct Sender {
    frames: Vec<(Topic, Vec<u8>, bool)>,
    reader_up: mpsc::Receiver<()>,
    reader_done: Arc<AtomicBool>,
    /// Frames sent only once `go` says so, after `frames`; `sent` is told once `frames` are
    /// published.
    later: Vec<(Topic, Vec<u8>)>,
    sent: Option<mpsc::Sender<()>>,
    go: Option<mpsc::Receiver<()>>,
}

impl Node for Sender {
    fn label(&self) -> String {
        "sender".into()
    }
    fn subscriptions(&self) -> Vec<Topic> {
        vec![Topic::Control] // a loop waits on something; nothing comes
    }
    fn publications(&self) -> Vec<Topic> {
        self.frames.iter().map(|(t, _, _)| *t).collect()
    }
    fn start(&mut self, out: &mut Outbox) {
        self.reader_up
            .recv_timeout(Duration::from_secs(20))
            .expect("the reader starts");
        // the reader is blocked on its door by now, not looking at it between two waits
        std::thread::sleep(Duration::from_millis(100));
        for (t, f, quiet) in self.frames.drain(..) {
            if quiet {
                out.send_quiet(t, f);
            } else {
                out.send(t, f);
            }
        }
    }
    fn on_frame(&mut self, _: Topic, _: &[u8], _: &mut Outbox) {}
    fn reject_frame(&mut self, _: Topic, _: &'static str) {}
    fn on_idle(&mut self, _: Duration, out: &mut Outbox) -> Result<(), String> {
        // the loop has published what `start` sent (and marked the door) by its first idle
        if let Some(sent) = self.sent.take() {
            let _ = sent.send(());
        }
        if self.go.as_ref().is_some_and(|g| g.try_recv().is_ok()) {
            self.go = None;
            for (t, f) in self.later.drain(..) {
                out.send(t, f);
            }
        }
        Ok(())
    }
    fn status(&self) -> Option<(Topic, Vec<u8>)> {
        None
    }
    fn done(&self) -> bool {
        self.reader_done.load(Ordering::SeqCst)
    }
}

/// Takes frames until it has `want`, noting each with the time since its start.
struct Reader {
    topics: Vec<Topic>,
    want: usize,
    got: Vec<(Topic, Vec<u8>, Duration)>,
    up: Option<mpsc::Sender<()>>,
    since: Option<Instant>,
}

impl Node for Reader {
    fn label(&self) -> String {
        "reader".into()
    }
    fn subscriptions(&self) -> Vec<Topic> {
        self.topics.clone()
    }
    fn start(&mut self, _: &mut Outbox) {
        self.since = Some(Instant::now());
        let _ = self.up.take().expect("one start").send(());
    }
    fn on_frame(&mut self, t: Topic, f: &[u8], _: &mut Outbox) {
        let at = self.since.expect("started").elapsed();
        self.got.push((t, f.to_vec(), at));
    }
    fn reject_frame(&mut self, t: Topic, why: &'static str) {
        panic!("{} frame refused: {why}", t.name());
    }
    fn on_idle(&mut self, _: Duration, _: &mut Outbox) -> Result<(), String> {
        if self
            .since
            .is_some_and(|s| s.elapsed() > Duration::from_secs(30))
        {
            return Err("no frames in 30 s".into());
        }
        Ok(())
    }
    fn status(&self) -> Option<(Topic, Vec<u8>)> {
        None
    }
    fn done(&self) -> bool {
        self.got.len() >= self.want
    }
}

/// Run a sender of `frames` and a reader of `topics` (whose loop ticks every `tick`) in one
/// run of their own; what the reader took.
fn exchange(
    tag: u64,
    frames: Vec<(Topic, Vec<u8>, bool)>,
    topics: Vec<Topic>,
    tick: Duration,
) -> Vec<(Topic, Vec<u8>, Duration)> {
    exchange_with_stranger(tag, frames, Vec::new(), topics, tick)
}

/// [`exchange`], with `later` sent after `frames` once a stranger has cleared every ring and
/// mark on the reader's doorbell (when there are `later` frames).
fn exchange_with_stranger(
    tag: u64,
    frames: Vec<(Topic, Vec<u8>, bool)>,
    later: Vec<(Topic, Vec<u8>)>,
    topics: Vec<Topic>,
    tick: Duration,
) -> Vec<(Topic, Vec<u8>, Duration)> {
    let run = format!(
        "{:x}",
        0x0a1e_0000_0000 + tag * 0x1_0000 + std::process::id() as u64
    );
    let mut cfg = Config::default();
    set_prefix(&mut cfg, &run).unwrap();
    let key = RunKey::generate().unwrap();
    let want = frames.len() + later.len();
    let stranger = !later.is_empty();
    let (sent, first_sent) = mpsc::channel();
    let (go, went) = mpsc::channel();
    let (up, reader_up) = mpsc::channel();
    let reader_done = Arc::new(AtomicBool::new(false));
    let timing = |tick| LoopTiming {
        tick,
        ..LoopTiming::default()
    };
    let transport = |label: &str, tick| {
        let mut t = IpcTransport::new(
            &cfg,
            &run,
            label,
            1,
            timing(tick),
            Membership::Member(key.clone()),
        )
        .unwrap();
        t.create_all().unwrap();
        t
    };
    std::thread::scope(|s| {
        let done = reader_done.clone();
        let sender = s.spawn(|| {
            let mut node = Sender {
                frames,
                reader_up,
                reader_done: done,
                later,
                sent: Some(sent),
                go: Some(went),
            };
            transport("sender", Duration::from_millis(10))
                .run(&mut node)
                .unwrap();
        });
        if stranger {
            let transport = &transport;
            s.spawn(move || {
                first_sent
                    .recv_timeout(Duration::from_secs(20))
                    .expect("the first frames are sent");
                let t = transport("stranger", Duration::from_millis(10));
                assert!(t.clear_door(Place::Agent(0)), "no door");
                go.send(()).unwrap();
            });
        }
        let mut node = Reader {
            topics,
            want,
            got: Vec::new(),
            up: Some(up),
            since: None,
        };
        let mut reader = transport("reader", tick);
        let ran = reader.run(&mut node);
        reader_done.store(true, Ordering::SeqCst);
        sender.join().unwrap();
        ran.unwrap();
        drop(reader);
        // the doorbell's file is the launcher's to remove in a run
        let door = memas_bus::ipc::door::door_path(&prefix_of(&run), Place::Agent(0));
        let _ = std::fs::remove_file(door);
        node.got
    })
}

#[test]
fn a_quiet_frame_is_taken_with_the_frame_that_follows_it_before_it() {
    let tick = Duration::from_secs(5);
    let got = exchange(
        1,
        vec![
            (Topic::Ptl, b"tuples".to_vec(), true),
            (Topic::Obs(0), b"observation".to_vec(), false),
        ],
        vec![Topic::Obs(0), Topic::Ptl],
        tick,
    );
    tuples_then_observation_in_one_wake(&got, tick);
}

/// The tuples, then the observation (though the reader subscribes to the tuples last), both
/// well before the tick: with the quiet frame left to the tick it would come `tick` later.
fn tuples_then_observation_in_one_wake(got: &[(Topic, Vec<u8>, Duration)], tick: Duration) {
    let order: Vec<(Topic, &[u8])> = got.iter().map(|(t, f, _)| (*t, &f[..])).collect();
    assert_eq!(
        order,
        [
            (Topic::Ptl, &b"tuples"[..]),
            (Topic::Obs(0), &b"observation"[..])
        ],
        "the quiet frame first"
    );
    let last = got.last().unwrap().2;
    assert!(
        last < tick / 2,
        "both in one wake, not at the tick: {last:?}"
    );
}

#[test]
fn a_quiet_frame_that_nothing_follows_comes_at_the_next_tick() {
    let got = exchange(
        2,
        vec![(Topic::Reports, b"report".to_vec(), true)],
        vec![Topic::Reports],
        Duration::from_millis(100),
    );
    assert_eq!(got.len(), 1);
    assert_eq!((got[0].0, &got[0].1[..]), (Topic::Reports, &b"report"[..]));
}

/// A stranger clears the mark the quiet frame left on the reader's doorbell before the
/// notified frame rings it: the quiet frame is still handled first, for the reader drains its
/// quiet services before it hands over a notified frame (the digest must not rest on marks a
/// stranger can clear).
#[test]
fn a_quiet_frame_whose_mark_a_stranger_cleared_is_still_taken_before_the_frame_after_it() {
    let tick = Duration::from_secs(5);
    let got = exchange_with_stranger(
        3,
        vec![(Topic::Ptl, b"tuples".to_vec(), true)],
        vec![(Topic::Obs(0), b"observation".to_vec())],
        vec![Topic::Obs(0), Topic::Ptl],
        tick,
    );
    tuples_then_observation_in_one_wake(&got, tick);
}
