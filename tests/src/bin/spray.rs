//! A foreign process for the fault tests: joins a live run's iceoryx2 prefix and publishes
//! malformed frames (random bytes, truncated frames, a wrong protocol version, a wrong run id)
//! on one service or on every service of the run, in rounds (one frame per service per round,
//! `--pace-us` apart). Prints how many frame deliveries reached a subscriber (a frame on a
//! service with k subscribers counts k times): every one must come back as a counted rejection.
//!
//! A frame is only counted if its subscriber reads it, and iceoryx2's queue of one
//! publisher–subscriber connection overflows safely: a subscriber that stalls for more rounds
//! than its queue holds (8 on the smallest) loses the spray's oldest frames on that connection,
//! "delivered" but never read. Pacing alone cannot rule that out on a loaded machine, so with
//! `--confirm-every N` the spray stops after every N rounds (N < 8) until the run's processes
//! report, on their status services, as many rejections as it has delivered: no connection
//! then ever holds more than N of its frames, and the count is exact however the processes are
//! scheduled. The status services themselves are then not sprayed (their latest sample is what
//! the spray reads; nothing in a run subscribes to them).

use std::time::{Duration, Instant};

use clap::Parser;
use memas_bus::auth::RunKey;
use memas_bus::codec::{decode, encode, Header};
use memas_bus::ipc::{load_config, IpcTransport, Latest, Membership};
use memas_bus::messages::{Act, Kind, Status};
use memas_bus::{LoopTiming, Topic};

#[derive(Parser)]
struct Args {
    /// The run's iceoryx2 config (`<run dir>/config/iceoryx2.toml`).
    #[arg(long)]
    iox_config: std::path::PathBuf,
    #[arg(long)]
    run_id: String,
    /// Agents in the run (for the services' QoS).
    #[arg(long)]
    agents: usize,
    /// The agent whose action service is sprayed (without --all).
    #[arg(long, default_value_t = 0)]
    agent: u32,
    /// Spray every service of the run, not only one action service.
    #[arg(long)]
    all: bool,
    /// Frames in all.
    #[arg(long, default_value_t = 40)]
    frames: usize,
    /// Pause between rounds, µs.
    #[arg(long, default_value_t = 3000)]
    pace_us: u64,
    /// Pose as a process of another run that has this run's config and prefix: its services
    /// then carry run id ID in their attributes.
    #[arg(long, value_name = "ID")]
    as_run: Option<String>,
    /// Wait after every N rounds (and at the end) until the run has counted every delivery so
    /// far; 0 = never. At most 7 (the smallest queue is 8).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..8))]
    confirm_every: u32,
    /// Add frames made from the run's own: valid headers of the run with random bodies,
    /// genuine frames (tag and all) with one bit flipped, and genuine frames replayed as
    /// they were — the first frame seen on each service, so old by the time it returns.
    #[arg(long)]
    forged: bool,
    /// Send only frames this long (bytes of nothing), through a publisher of the spray's
    /// own with a slice that long, as fast as `--pace-us` lets it (a flood of long frames).
    #[arg(long, value_name = "BYTES")]
    long: Option<usize>,
    /// Longest wait for one confirmation, s: past it the spray fails, naming the counts.
    #[arg(long, default_value_t = 60)]
    confirm_timeout_s: u64,
}

/// How long every process of the run must have said it is done, its count still short, before
/// the spray says the run ended before it: past the world's drain at the end (3 s) and its
/// statuses' period.
const ENDED: Duration = Duration::from_secs(5);

/// The run's counted rejections, from the latest sample of each process's status service.
struct Counted {
    statuses: Latest,
    processes: usize,
}

impl Counted {
    fn new(t: &mut IpcTransport, agents: usize) -> Self {
        let topics = Topic::statuses(agents);
        Counted {
            statuses: t.watch(&topics),
            processes: topics.len(),
        }
    }

    /// The rejections counted so far, and whether every process of the run is done (none
    /// drains anything more); `None` until every process (the world and each agent) has
    /// published a status.
    fn now(&mut self) -> Option<(u64, bool)> {
        let latest = self.statuses.poll();
        if latest.len() < self.processes {
            return None;
        }
        let (mut sum, mut done) = (0, true);
        for f in latest.values() {
            let st = decode::<Status>(f).ok()?.1;
            sum += st.rejected_frames;
            done &= st.done;
        }
        Some((sum, done))
    }

    /// The rejections counted so far on each service, over every process.
    fn by_service(&mut self) -> std::collections::BTreeMap<String, u64> {
        let mut by = std::collections::BTreeMap::new();
        for f in self.statuses.poll().values() {
            let Ok((_, st)) = decode::<Status>(f) else {
                continue;
            };
            for (k, n) in st.rejected_by {
                let service = k.split(": ").next().unwrap_or(&k).to_string();
                *by.entry(service).or_insert(0) += n;
            }
        }
        by
    }

    /// Wait until the run has counted `delivered` rejections (counts only grow); past
    /// `timeout`, fail naming the counts, and the services where they fall short of
    /// `delivered_by`.
    fn wait_for(
        &mut self,
        delivered: usize,
        delivered_by: &std::collections::BTreeMap<String, u64>,
        timeout: Duration,
    ) {
        let t0 = Instant::now();
        let mut last = None;
        // since when every process has said it is done: the world says so while it drains
        // (for up to 3 s, still counting), so only a count short for longer is final
        let mut all_done: Option<Instant> = None;
        while t0.elapsed() < timeout {
            let now = self.now();
            last = now.map(|(n, _)| n);
            match now {
                Some((n, _)) if n >= delivered as u64 => return,
                Some((n, true)) => {
                    if all_done.get_or_insert_with(Instant::now).elapsed() > ENDED {
                        eprintln!(
                            "the run ended before it counted every delivery ({n} of \
                             {delivered}): make it longer than the spray"
                        );
                        std::process::exit(1);
                    }
                }
                _ => all_done = None,
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let counted = self.by_service();
        let short: Vec<String> = delivered_by
            .iter()
            .filter(|(k, n)| counted.get(*k).copied().unwrap_or(0) != **n)
            .map(|(k, n)| format!("{k}: {} of {n}", counted.get(k).copied().unwrap_or(0)))
            .collect();
        eprintln!(
            "the run counted {last:?} rejections of {delivered} deliveries after {} s; \
             services counted otherwise than delivered: {short:?}",
            timeout.as_secs()
        );
        std::process::exit(1);
    }
}

/// What the spray sends next on a service.
enum Spray {
    /// Through the transport's raw send (its length checked as a sender would).
    Raw(Vec<u8>),
    /// As it is on the wire, tag included (a genuine frame replayed or a bit of it flipped).
    Wire(Vec<u8>),
    /// A frame this long.
    Long(usize),
}

/// The run's services to spray: every one (`--all`; but the statuses while the run's counts
/// are confirmed, for the launcher reads them) or the one agent's action.
fn topics_of(a: &Args, confirming: bool) -> Vec<Topic> {
    if a.all {
        let mut v = Topic::all(a.agents);
        if confirming {
            v.retain(|t| !matches!(t, Topic::Status(_) | Topic::WorldStatus));
        }
        v
    } else {
        vec![Topic::Act(a.agent)]
    }
}

/// The first genuine frame of each service, as it came (with `--forged`), watched for up to
/// 3 s.
fn genuine_frames(
    t: &mut IpcTransport,
    topics: &[Topic],
    forged: bool,
) -> std::collections::HashMap<Topic, Vec<u8>> {
    if !forged {
        return Default::default();
    }
    let mut w = t.watch_wire(topics);
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(3) && w.poll().len() < topics.len() {
        std::thread::sleep(Duration::from_millis(1));
    }
    w.poll().clone()
}

/// The `k`th frame of the spray on a service whose genuine frame is `own` (if one was seen):
/// random bytes, a cut header, a bad version, another run's frame, a genuine header with a
/// random body, and (with `--forged`) a genuine frame with a bit flipped or as it was.
fn spray_frame(
    a: &Args,
    k: usize,
    own: Option<&Vec<u8>>,
    good: &[u8],
    run: u64,
    x: &mut u64,
) -> Spray {
    if let Some(len) = a.long {
        return Spray::Long(len);
    }
    let mut next = || memas_tests::xorshift(x);
    let kinds = if a.forged { 7 } else { 4 };
    Spray::Raw(match k % kinds {
        // a valid header of the run (a genuine one where there is one), a random body
        4 => {
            let head = own
                .and_then(|w| w.get(..memas_bus::codec::HEADER_LEN))
                .unwrap_or(&good[..memas_bus::codec::HEADER_LEN]);
            let mut f = head.to_vec();
            f.extend((0..24).map(|_| next() as u8));
            f
        }
        // a genuine frame with one bit flipped, or as it was: sent as they are
        5 | 6 if own.is_some() => {
            let mut w = own.unwrap().clone();
            if k % kinds == 5 {
                let b = next() as usize % (w.len() * 8);
                w[b / 8] ^= 1 << (b % 8);
            }
            return Spray::Wire(w);
        }
        0 | 5 | 6 => (0..40).map(|_| next() as u8).collect(),
        1 => good[..20].to_vec(),
        2 => {
            let mut f = good.to_vec();
            f[4] = 0xee;
            f
        }
        _ => encode(
            &Header::new(run ^ 1, a.agent, Kind::Act as u16, 0, 0),
            &Act { action: 2 },
        )
        .unwrap(),
    })
}

fn main() {
    let a = Args::parse();
    let (cfg, claimed) = match &a.as_run {
        Some(other) => (
            memas_bus::ipc::load_run_config(&a.iox_config).expect("config"),
            other.clone(),
        ),
        None => (
            load_config(&a.iox_config, &a.run_id).expect("config"),
            a.run_id.clone(),
        ),
    };
    // a stranger: it has the run's config but not its key, so it signs with a key of its own
    let stranger = Membership::Member(RunKey::generate().expect("random source"));
    let mut t = IpcTransport::new(
        &cfg,
        &claimed,
        "intruder",
        a.agents,
        LoopTiming::default(),
        stranger,
    )
    .expect("node");
    let mut refused: Option<(usize, String)> = None;
    let run = u64::from_str_radix(&a.run_id, 16).expect("hex run id");
    let mut confirm = (a.confirm_every > 0).then(|| Counted::new(&mut t, a.agents));
    let timeout = Duration::from_secs(a.confirm_timeout_s);
    let topics = topics_of(&a, confirm.is_some());
    let good = encode(
        &Header::new(run, a.agent, Kind::Act as u16, 0, 0),
        &Act { action: 2 },
    )
    .unwrap();
    let genuine = genuine_frames(&mut t, &topics, a.forged);
    eprintln!("genuine frames to replay: {} services", genuine.len());
    let mut delivered = 0usize;
    let mut delivered_by = std::collections::BTreeMap::<String, u64>::new();
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut k = 0usize;
    let mut rounds = 0u32;
    'rounds: loop {
        for &topic in &topics {
            if k == a.frames {
                break 'rounds;
            }
            let sent = match spray_frame(&a, k, genuine.get(&topic), &good, run, &mut x) {
                Spray::Long(len) => t.send_long(topic, len),
                Spray::Wire(w) => t.send_wire(topic, &w),
                Spray::Raw(f) => t.send_raw(topic, &f),
            };
            match sent {
                Ok(n) => {
                    delivered += n;
                    *delivered_by.entry(topic.name()).or_insert(0) += n as u64;
                }
                Err(e) => refused.get_or_insert((0, e.to_string())).0 += 1,
            }
            k += 1;
        }
        rounds += 1;
        if let Some(c) = confirm
            .as_mut()
            .filter(|_| rounds.is_multiple_of(a.confirm_every))
        {
            c.wait_for(delivered, &delivered_by, timeout);
        }
        if a.pace_us > 0 {
            std::thread::sleep(Duration::from_micros(a.pace_us));
        }
    }
    if let Some(c) = confirm.as_mut() {
        c.wait_for(delivered, &delivered_by, timeout);
    }
    if let Some((n, first)) = refused {
        eprintln!("{n} sends refused, the first: {first}");
    }
    println!("{delivered}");
}
