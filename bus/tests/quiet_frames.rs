//! Quiet frames over iceoryx2 (docs/protocol.md, "Quiet frames"): a frame published without a
//! notification is taken at the reader's next wake, whichever service woke it, before the
//! frame that woke it; with nothing after it, at the reader's next tick.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use memas_bus::auth::RunKey;
use memas_bus::ipc::{set_prefix, Config, IpcTransport, Membership};
use memas_bus::{LoopTiming, Node, Outbox, Topic, Transport};

/// Sends its frames once the reader is subscribed, then waits for the reader to finish (a
/// publisher that went away could take its samples with it).
struct Sender {
    frames: Vec<(Topic, Vec<u8>, bool)>,
    reader_up: mpsc::Receiver<()>,
    reader_done: Arc<AtomicBool>,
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
    fn on_idle(&mut self, _: Duration, _: &mut Outbox) -> Result<(), String> {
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
    let run = format!(
        "{:x}",
        0x0a1e_0000_0000 + tag * 0x1_0000 + std::process::id() as u64
    );
    let mut cfg = Config::default();
    set_prefix(&mut cfg, &run).unwrap();
    let key = RunKey::generate().unwrap();
    let want = frames.len();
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
            };
            transport("sender", Duration::from_millis(10))
                .run(&mut node)
                .unwrap();
        });
        let mut node = Reader {
            topics,
            want,
            got: Vec::new(),
            up: Some(up),
            since: None,
        };
        let ran = transport("reader", tick).run(&mut node);
        reader_done.store(true, Ordering::SeqCst);
        sender.join().unwrap();
        ran.unwrap();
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
    let order: Vec<(Topic, &[u8])> = got.iter().map(|(t, f, _)| (*t, &f[..])).collect();
    assert_eq!(
        order,
        [
            (Topic::Ptl, &b"tuples"[..]),
            (Topic::Obs(0), &b"observation"[..])
        ],
        "the quiet frame first, though the reader subscribes to it last"
    );
    // with the quiet frame left to the tick, it would have come 5 s after the other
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
