//! `memas bench ipc`: per-step round-trip latency of the live system with 1, 2, 4 and 8 agent
//! processes, against a bare ping-pong over the same iceoryx2 transport between the same
//! number of processes (no protocol, no learning), and the wall time of the multi-process run
//! against the in-process run of the same scenario — all measured in the same run.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use memas_bus::codec::{decode_header, encode, Header};
use memas_bus::ipc::{IpcTransport, Membership};
use memas_bus::messages::{Act, Control, Kind, WORLD};
use memas_bus::{LoopTiming, Node, Outbox, Topic, Transport};
use memas_world::process::percentiles;
use serde_json::{json, Value};

use crate::bench::timed_launch;
use crate::files::bin_dir;
use crate::run::iceoryx_files::remove_stale;
use crate::run::iceoryx_files::write_run_config;
use crate::run::in_process::{new_run_id, run_in_process};
use crate::scenario::resolve;
use crate::Failure;

/// The leader of the bare ping-pong: one "step" = a ping to every echo process, then every
/// pong back — the shape of one phase of the world's step.
struct Leader {
    n: usize,
    rounds: usize,
    run: u64,
    hello: Vec<bool>,
    got: usize,
    round: usize,
    t0: Instant,
    lat: Vec<f32>,
    done: bool,
}

impl Leader {
    fn ping(&mut self, out: &mut Outbox) {
        self.got = 0;
        self.t0 = Instant::now();
        for i in 0..self.n {
            let h = Header::new(self.run, WORLD, Kind::Obs as u16, 0, self.round as u32);
            out.send(
                Topic::Obs(i as u32),
                encode(&h, &Act { action: 0 }).expect("encodes"),
            );
        }
    }
}

impl Node for Leader {
    fn label(&self) -> String {
        "bench-leader".into()
    }
    fn subscriptions(&self) -> Vec<Topic> {
        (0..self.n as u32).map(Topic::Act).collect()
    }
    fn start(&mut self, _out: &mut Outbox) {}
    fn reject_frame(&mut self, _topic: Topic, _reason: &'static str) {}
    fn on_frame(&mut self, topic: Topic, frame: &[u8], out: &mut Outbox) {
        let (Topic::Act(i), Ok(h)) = (topic, decode_header(frame)) else {
            return;
        };
        if h.kind == Kind::Hello as u16 {
            if !self.hello[i as usize] {
                self.hello[i as usize] = true;
                if self.hello.iter().all(|x| *x) {
                    self.ping(out);
                }
            }
            return;
        }
        if h.step as usize != self.round {
            return;
        }
        self.got += 1;
        if self.got == self.n {
            self.lat.push(self.t0.elapsed().as_secs_f32() * 1e6);
            self.round += 1;
            if self.round == self.rounds {
                let h = Header::new(self.run, WORLD, Kind::Control as u16, 0, 0);
                out.send(
                    Topic::Control,
                    encode(&h, &Control::Shutdown).expect("encodes"),
                );
                self.done = true;
            } else {
                self.ping(out);
            }
        }
    }
    fn on_idle(&mut self, idle: Duration, _out: &mut Outbox) -> Result<(), String> {
        if idle > Duration::from_secs(30) {
            return Err("bench ping-pong stalled".into());
        }
        Ok(())
    }
    fn status(&self) -> Option<(Topic, Vec<u8>)> {
        None
    }
    fn done(&self) -> bool {
        self.done
    }
}

/// The echo side (`memas bench-echo`): answer every ping on the own action service.
pub struct Echo {
    pub index: u32,
    pub run: u64,
    pinged: bool,
    done: bool,
    ticks: u64,
}

impl Echo {
    pub fn new(index: u32, run: u64) -> Echo {
        Echo {
            index,
            run,
            pinged: false,
            done: false,
            ticks: 0,
        }
    }
    fn hello(&self, out: &mut Outbox) {
        let h = Header::new(self.run, self.index, Kind::Hello as u16, 0, 0);
        out.send(
            Topic::Act(self.index),
            encode(&h, &Act { action: 0 }).expect("encodes"),
        );
    }
}

impl Node for Echo {
    fn label(&self) -> String {
        format!("bench-echo-{}", self.index)
    }
    fn subscriptions(&self) -> Vec<Topic> {
        vec![Topic::Obs(self.index), Topic::Control]
    }
    fn start(&mut self, out: &mut Outbox) {
        self.hello(out);
    }
    fn reject_frame(&mut self, _topic: Topic, _reason: &'static str) {}
    fn on_frame(&mut self, topic: Topic, frame: &[u8], out: &mut Outbox) {
        let Ok(h) = decode_header(frame) else { return };
        match topic {
            Topic::Control => self.done = true,
            _ => {
                self.pinged = true;
                let r = Header::new(self.run, self.index, Kind::Act as u16, 0, h.step);
                out.send(
                    Topic::Act(self.index),
                    encode(&r, &Act { action: 0 }).expect("encodes"),
                );
            }
        }
    }
    fn on_idle(&mut self, idle: Duration, out: &mut Outbox) -> Result<(), String> {
        self.ticks += 1;
        if !self.pinged && self.ticks.is_multiple_of(4) {
            self.hello(out);
        }
        if idle > Duration::from_secs(60) {
            return Err("no ping for a minute".into());
        }
        Ok(())
    }
    fn status(&self) -> Option<(Topic, Vec<u8>)> {
        None
    }
    fn done(&self) -> bool {
        self.done
    }
}

fn ping_pong(n: usize, rounds: usize, tmp: &std::path::Path) -> Result<[f64; 5], Failure> {
    let run_id = new_run_id();
    let dir = tmp.join(format!("pingpong-{n}"));
    let (cfg, iox) = write_run_config(&dir, &run_id)?;
    let run = memas_bus::process::parse_run_id(&run_id).map_err(|e| Failure::Io(e.to_string()))?;
    let key = memas_bus::auth::RunKey::generate().map_err(Failure::Io)?;
    let mut t = IpcTransport::new(
        &cfg,
        &run_id,
        "bench-leader",
        n,
        LoopTiming::default(),
        Membership::Member(key.clone()),
    )
    .map_err(|e| Failure::Io(e.to_string()))?;
    t.create_all().map_err(|e| Failure::Io(e.to_string()))?;
    let me = std::env::current_exe().map_err(|e| Failure::Io(e.to_string()))?;
    let mut kids: Vec<Child> = (0..n)
        .map(|i| {
            Command::new(&me)
                .args(["bench-echo", "--run-id", &run_id, "--iox-config"])
                .arg(&iox)
                .args(["--agents", &n.to_string(), "--index", &i.to_string()])
                .stdout(Stdio::null())
                .stdin(Stdio::piped())
                .spawn()
                .and_then(|mut c| crate::run::procs::hand_key(&mut c, &key).map(|()| c))
                .map_err(|e| Failure::Io(format!("spawn echo: {e}")))
        })
        .collect::<Result<_, _>>()?;
    let mut leader = Leader {
        n,
        rounds,
        run,
        hello: vec![false; n],
        got: 0,
        round: 0,
        t0: Instant::now(),
        lat: Vec::new(),
        done: false,
    };
    let r = t.run(&mut leader);
    for k in kids.iter_mut() {
        let _ = k.wait();
    }
    drop(t);
    remove_stale(&memas_bus::ipc::prefix_of(&run_id));
    r.map_err(|e| Failure::Io(e.to_string()))?;
    Ok(steady_percentiles(&leader.lat))
}

/// Percentiles of round-trip times without the first rounds (page faults, connection set-up).
fn steady_percentiles(lat: &[f32]) -> [f64; 5] {
    let skip = (lat.len() / 20).min(100);
    percentiles(&lat[skip..])
}

/// How a failure to keep the floor's thread on its core starts.
const PINNED: &str = "keeping the floor's thread on its core";

/// Where a floor's two processes run: free on any core, or both kept on one — as a
/// multi-process experiment keeps a run (`launch::plan`).
#[derive(Clone, Copy)]
enum Placement {
    Free,
    OneCore(usize),
}

impl Placement {
    fn name(self) -> String {
        match self {
            Placement::Free => "free".into(),
            Placement::OneCore(c) => format!("cpu{c}"),
        }
    }

    /// `f` on a thread of its own kept where this says, so that the echo process it starts
    /// inherits the place (a thread's CPU mask passes to what it spawns) and the rest of the
    /// benchmark stays free. A thread the kernel will not keep there fails with the reason.
    fn run<T: Send>(self, f: impl FnOnce() -> Result<T, Failure> + Send) -> Result<T, Failure> {
        std::thread::scope(|s| {
            s.spawn(|| {
                if let Placement::OneCore(c) = self {
                    memas_bus::process::pin_this_thread(c)
                        .map_err(|e| Failure::Io(format!("{PINNED}: {e}")))?;
                }
                f()
            })
            .join()
            .map_err(|_| Failure::Io("a floor's thread panicked".into()))?
        })
    }
}

/// One floor's round trips: `leader` against an echo process spawned as `memas bench-echo
/// ARGS` (its standard input and output piped to the leader if `piped`), killed if the leader
/// fails; percentiles as [`ping_pong`]'s.
fn floor(
    at: Placement,
    echo_args: &[&std::ffi::OsStr],
    piped: bool,
    leader: impl FnOnce(&mut Child) -> Result<Vec<f32>, memas_bus::BusError> + Send,
) -> Result<[f64; 5], Failure> {
    let me = std::env::current_exe().map_err(|e| Failure::Io(e.to_string()))?;
    let stdio = || if piped { Stdio::piped() } else { Stdio::null() };
    let lat = at.run(|| {
        let mut kid = Command::new(&me)
            .arg("bench-echo")
            .args(echo_args)
            .stdin(stdio())
            .stdout(stdio())
            .spawn()
            .map_err(|e| Failure::Io(format!("spawn a floor's echo: {e}")))?;
        let r = leader(&mut kid);
        if r.is_err() {
            let _ = kid.kill();
        }
        let _ = kid.wait();
        r.map_err(|e| Failure::Io(e.to_string()))
    })?;
    Ok(steady_percentiles(&lat))
}

/// The minimal iceoryx2 round trip ([`memas_bus::ipc_bare`]) between this process and one
/// echo process.
fn bare(rounds: usize, tmp: &std::path::Path, at: Placement) -> Result<[f64; 5], Failure> {
    let run_id = new_run_id();
    let (cfg, iox) = write_run_config(&tmp.join(format!("bare-{}", at.name())), &run_id)?;
    let args: Vec<&std::ffi::OsStr> = ["--bare", "--run-id", &run_id, "--iox-config"]
        .into_iter()
        .map(std::ffi::OsStr::new)
        .chain([iox.as_os_str()])
        .collect();
    let r = floor(at, &args, false, |_| {
        memas_bus::ipc_bare::leader(&cfg, &run_id, rounds)
    });
    remove_stale(&memas_bus::ipc::prefix_of(&run_id));
    r
}

/// The operating system's own floor ([`memas_bus::ipc_bare::os`]): a Unix-datagram round trip
/// between this process and one echo process.
fn os_floor(rounds: usize, tmp: &std::path::Path, at: Placement) -> Result<[f64; 5], Failure> {
    let dir = tmp.join(format!("os-floor-{}", at.name()));
    std::fs::create_dir_all(&dir).map_err(|e| Failure::Io(e.to_string()))?;
    let args = [std::ffi::OsStr::new("--os-floor"), dir.as_os_str()];
    let r = floor(at, &args, false, |_| {
        memas_bus::ipc_bare::os::leader(&dir, rounds)
    });
    let _ = std::fs::remove_dir_all(&dir);
    r
}

/// How long the pipe floor may take before its echo is killed (its reads have no timeout of
/// their own); the datagram floors' reads give up after a few seconds of silence alike.
const PIPE_FLOOR_LIMIT: Duration = Duration::from_secs(60);

/// The floor near a futex's wake-up ([`memas_bus::ipc_bare::os::pipe_leader`]): a pipe round
/// trip between this process and one echo process. An echo that does not finish within
/// [`PIPE_FLOOR_LIMIT`] (stopped, say) is killed, which ends the leader's read.
fn pipe_floor(rounds: usize, at: Placement) -> Result<[f64; 5], Failure> {
    let args = [std::ffi::OsStr::new("--pipe-floor")];
    floor(at, &args, true, |kid| {
        let (Some(mut to), Some(mut from)) = (kid.stdin.take(), kid.stdout.take()) else {
            unreachable!("the pipe floor's echo is spawned with both piped");
        };
        std::thread::scope(|s| {
            let (done, finished) = std::sync::mpsc::channel();
            // a thread made here keeps the placement's CPU mask
            let leader = s.spawn(move || {
                let r = memas_bus::ipc_bare::os::pipe_leader(&mut to, &mut from, rounds);
                let _ = done.send(());
                r
            });
            if finished.recv_timeout(PIPE_FLOOR_LIMIT).is_err() {
                let _ = kid.kill();
            }
            leader.join().unwrap_or_else(|_| {
                Err(memas_bus::BusError::Ipc(
                    "the pipe floor's leader panicked".into(),
                ))
            })
        })
    })
}

/// A floor at both placements: free and on one core (NaN where the kernel names no CPU).
fn floors(
    measure: impl Fn(Placement) -> Result<[f64; 5], Failure>,
) -> Result<([f64; 5], [f64; 5]), Failure> {
    let free = measure(Placement::Free)?;
    let one = match memas_bus::process::allowed_cpus().first() {
        Some(&c) => match measure(Placement::OneCore(c)) {
            // a host that will not keep a thread on a core loses that figure, not the run
            Err(Failure::Io(e)) if e.starts_with(PINNED) => {
                tracing::warn!("bench ipc: no one-core floor: {e}");
                [f64::NAN; 5]
            }
            r => r?,
        },
        None => [f64::NAN; 5],
    };
    Ok((free, one))
}

fn pct_json(p: [f64; 5]) -> Value {
    json!({"p50": p[0], "p90": p[1], "p99": p[2], "max": p[3], "rounds": p[4]})
}

/// Run the benchmark; `scale` shortens it (tests).
/// The default scenario (3 navigators, 3 predators) launched on one host and over the two
/// domains of `launch/hosts/two-local.toml` (the predators in the second, so every step crosses
/// zenoh twice each way): per-step time, wall time, and whether the digests agree.
fn over_hosts(missions: u64, tmp: &std::path::Path) -> Result<Value, Failure> {
    let sc = resolve(
        None,
        &[
            format!("missions={missions}"),
            "runtime.measure_steps=true".into(),
        ],
    )?;
    let mut h = crate::run::hosts::Hosts::load(
        &crate::run::hosts::shipped_two_local(),
        sc.navigators,
        sc.predators,
    )?;
    h.bind()?;
    let mut one = None;
    let mut two = None;
    for (name, hosts) in [("one-host", None), ("two-hosts", Some(&h))] {
        let run = timed_launch(&sc, &tmp.join(name), hosts)?;
        let slot = if hosts.is_none() { &mut one } else { &mut two };
        *slot = Some(run);
    }
    let ((a, wa), (b, wb)) = (one.expect("ran"), two.expect("ran"));
    let (sa, sb) = (
        a.step_us.unwrap_or([f64::NAN; 5]),
        b.step_us.unwrap_or([f64::NAN; 5]),
    );
    Ok(json!({
        "scenario": "the default (3 navigators, 3 chase predators), world and navigators in domain a, predators in domain b, zenoh over TCP on 127.0.0.1 (broker-config/zenoh.json5)",
        "missions": missions,
        "one_host_step_us": {"p50": sa[0], "p90": sa[1], "p99": sa[2], "max": sa[3], "steps": sa[4]},
        "two_hosts_step_us": {"p50": sb[0], "p90": sb[1], "p99": sb[2], "max": sb[3], "steps": sb[4]},
        "step_p50_two_vs_one": sb[0] / sa[0],
        "wall_one_host_s": wa,
        "wall_two_hosts_s": wb,
        "wall_two_vs_one": wb / wa,
        "same_digest": a.digest == b.digest,
    }))
}

pub fn ipc(scale: f64) -> Result<Value, Failure> {
    let tmp = std::env::temp_dir().join(format!("memas-bench-ipc-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).map_err(|e| Failure::Io(e.to_string()))?;
    let rounds = ((3000.0 * scale) as usize).max(50);
    let missions = ((400.0 * scale) as u64).max(10);
    let mut points = Vec::new();
    let _ = bin_dir()?;
    let (pipe_free, pipe_one) = floors(|at| pipe_floor(rounds, at))?;
    let (os_free, os_one) = floors(|at| os_floor(rounds, &tmp, at))?;
    let (bare_free, bare_one) = floors(|at| bare(rounds, &tmp, at))?;
    for &n in &[1usize, 2, 4, 8] {
        let raw = ping_pong(n, rounds, &tmp)?;
        let sc = resolve(
            None,
            &[
                format!("navigators={n}"),
                "predators=0".into(),
                "navigator.social=none".into(),
                format!("missions={missions}"),
                "runtime.measure_steps=true".into(),
            ],
        )?;
        let (multi, multi_s) = timed_launch(&sc, &tmp.join(format!("launch-{n}")), None)?;
        let mut in_sc = sc.clone();
        in_sc.runtime.measure_steps = true;
        let t1 = Instant::now();
        let single = run_in_process(&in_sc, 1, None)?;
        let single_s = t1.elapsed().as_secs_f64();
        let step = multi.step_us.unwrap_or([f64::NAN; 5]);
        let step_in = single.step_us.unwrap_or([f64::NAN; 5]);
        points.push(json!({
            "agents": n,
            "raw_pingpong_us": pct_json(raw),
            "system_step_us": {"p50": step[0], "p90": step[1], "p99": step[2], "max": step[3], "steps": step[4]},
            "in_process_step_us": {"p50": step_in[0], "p99": step_in[2]},
            "raw_p50_vs_bare_iceoryx2": raw[0] / bare_free[0],
            "step_p50_vs_raw": step[0] / raw[0],
            "step_p99_vs_raw": step[2] / raw[2],
            "wall_multi_process_s": multi_s,
            "wall_in_process_s": single_s,
            "multi_vs_in_process_wall": multi_s / single_s,
            "same_digest": multi.digest == single.digest,
        }));
    }
    let hosts = over_hosts(missions, &tmp)?;
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(json!({
        "benchmark": "ipc",
        "hosts": hosts,
        "machine": crate::bench::machine(),
        "step": "one world step of N navigators (no predators, no demonstrations): observations out, every action in, moves applied",
        "raw": "ping to N echo processes over the same iceoryx2 services and events, every pong back; no decoding beyond the header, no learning",
        "os_floor_us": pct_json(os_free),
        "os_floor_one_core_us": pct_json(os_one),
        "os_floor": "the operating system's own wake-up round trip: an 8-byte Unix-datagram ping-pong between this process and one echo process, each blocked in recv, no iceoryx2 (bus/src/ipc_bare.rs, os)",
        "pipe_floor_us": pct_json(pipe_free),
        "pipe_floor_one_core_us": pct_json(pipe_one),
        "pipe_floor": "a floor under any transport that sleeps to wait (a pipe's wake-up is within a few per cent of a futex's): an 8-byte value written into a pipe to one echo process and read back through a second pipe, each side blocked in read, no iceoryx2 (bus/src/ipc_bare.rs, os::pipe_leader)",
        "bare_iceoryx2_us": pct_json(bare_free),
        "bare_iceoryx2_one_core_us": pct_json(bare_one),
        "bare": "the minimal iceoryx2 round trip between this process and one echo process: a u64 sample published and notified, the peer blocked on its listener (Listener::timed_wait), receive, answer the same way; no WaitSet, no tick, no tags (bus/src/ipc_bare.rs)",
        "placements": "the floors' two processes free to run on any core, and (_one_core) both kept on the first allowed CPU, as a multi-process experiment keeps a run; the points, free, are against the free ones",
        "bare_p50_vs_os_floor": bare_free[0] / os_free[0],
        "bare_p50_vs_os_floor_one_core": bare_one[0] / os_one[0],
        "os_floor_p50_vs_pipe_floor": os_free[0] / pipe_free[0],
        "os_floor_p50_vs_pipe_floor_one_core": os_one[0] / pipe_one[0],
        "points": points,
    }))
}

/// The ipc benchmark's figures, for a person.
pub fn print(r: &Value) {
    let f = |k: &str, q: &str| r[k][q].as_f64().unwrap_or(f64::NAN);
    // a floor's p50 and p99, free and on one core
    let both = |free: &str, one: &str| {
        format!(
            "p50 {:.1} µs free, {:.1} µs on one core (p99 {:.1}, {:.1})",
            f(free, "p50"),
            f(one, "p50"),
            f(free, "p99"),
            f(one, "p99")
        )
    };
    // a floor's p50 against the floor under it, free and on one core
    let against = |key: &str, under: &str| {
        let g = |k: String| r[k].as_f64().unwrap_or(f64::NAN);
        format!(
            "; {:.2}× and {:.2}× the {under}",
            g(key.to_string()),
            g(format!("{key}_one_core"))
        )
    };
    println!(
        "pipe floor, near a futex's wake-up (1 echo process): {}",
        both("pipe_floor_us", "pipe_floor_one_core_us")
    );
    println!(
        "OS floor, a Unix-datagram round trip (1 echo process): {}{}",
        both("os_floor_us", "os_floor_one_core_us"),
        against("os_floor_p50_vs_pipe_floor", "pipe floor")
    );
    println!(
        "bare iceoryx2 round trip (1 echo process): {}{}",
        both("bare_iceoryx2_us", "bare_iceoryx2_one_core_us"),
        against("bare_p50_vs_os_floor", "OS floor")
    );
    println!("agents  raw p50/p99 µs   step p50/p99 µs   ×raw p50  multi/in-process wall");
    for p in r["points"].as_array().into_iter().flatten() {
        let f = |a: &str, b: &str| p[a][b].as_f64().unwrap_or(f64::NAN);
        println!(
            "{:>6}  {:>6.1} / {:>6.1}   {:>7.1} / {:>7.1}   {:>7.2}   {:>6.2}",
            p["agents"],
            f("raw_pingpong_us", "p50"),
            f("raw_pingpong_us", "p99"),
            f("system_step_us", "p50"),
            f("system_step_us", "p99"),
            p["step_p50_vs_raw"].as_f64().unwrap_or(f64::NAN),
            p["multi_vs_in_process_wall"].as_f64().unwrap_or(f64::NAN)
        );
    }
    let h = &r["hosts"];
    let f = |a: &str, b: &str| h[a][b].as_f64().unwrap_or(f64::NAN);
    println!(
        "over two domains bridged by zenoh ({} missions of the default scenario): step p50 {:.1} µs against {:.1} µs on one host ({:.2}×), p99 {:.1} against {:.1}; wall {:.2}×; same digest: {}",
        h["missions"],
        f("two_hosts_step_us", "p50"),
        f("one_host_step_us", "p50"),
        h["step_p50_two_vs_one"].as_f64().unwrap_or(f64::NAN),
        f("two_hosts_step_us", "p99"),
        f("one_host_step_us", "p99"),
        h["wall_two_vs_one"].as_f64().unwrap_or(f64::NAN),
        h["same_digest"]
    );
}
