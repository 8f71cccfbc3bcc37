//! A stranger on a run's zenoh network (issue 15, item 2): it reaches the run's router, in the
//! run's own namespace (the run id is no secret), and puts on every service it hears what a
//! process without the run key can make — random bytes, genuine frames with a bit flipped,
//! genuine frames re-tagged with a key of its own — and genuine frames replayed as they came.
//! A bridge must refuse all but the replays, and the replays must change nothing. Prints the
//! frames it put.
//!
//! With `--hide SECONDS` it tries instead to hide a lost host (issue 29): for that long it
//! holds a liveliness token for every domain under the keys the bridges once used
//! (`alive/<d>/<id>`), and replays every heartbeat it hears (`alive/<d>`), as it came, at full
//! speed. Prints the heartbeats it replayed (so far, every thousand or so, then in all).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use clap::Parser;
use memas_bridge::{zenoh_config, Links};
use memas_bus::auth::{split, RunKey};
use zenoh::Wait;

#[derive(Parser)]
struct Args {
    /// The router the run's bridges meet through (`tcp/127.0.0.1:7447`).
    #[arg(long)]
    router: String,
    #[arg(long)]
    run_id: String,
    /// The zenoh configuration the run's bridges start from.
    #[arg(long)]
    zenoh_config: std::path::PathBuf,
    /// Frames in all.
    #[arg(long, default_value_t = 2000)]
    frames: usize,
    /// Pause between frames, µs.
    #[arg(long, default_value_t = 1000)]
    pace_us: u64,
    /// Put only frames this long (bytes of nothing) on the services heard, as fast as
    /// `--pace-us` lets it (a flood of long frames).
    #[arg(long, value_name = "BYTES")]
    long: Option<usize>,
    /// Hide a lost host for this long, with tokens and replayed heartbeats (no frames).
    #[arg(long, value_name = "SECONDS")]
    hide: Option<u64>,
}

fn main() {
    let a = Args::parse();
    let cfg = zenoh_config(
        Some(&a.zenoh_config),
        &a.run_id,
        &Links::Router(vec![a.router.clone()]),
    )
    .expect("zenoh config");
    let session = zenoh::open(cfg).wait().expect("zenoh session");
    if let Some(secs) = a.hide {
        println!("{}", hide(&session, Duration::from_secs(secs)));
        return;
    }
    // the first genuine frame heard on each service, as it came (tag and all)
    let heard: Arc<Mutex<HashMap<String, Vec<u8>>>> = Arc::default();
    let _sub = {
        let heard = heard.clone();
        session
            .declare_subscriber("sim/**")
            .callback(move |s| {
                let mut h = heard.lock().unwrap();
                h.entry(s.key_expr().as_str().to_string())
                    .or_insert_with(|| s.payload().to_bytes().into_owned());
            })
            .wait()
            .expect("zenoh subscriber")
    };
    let t0 = Instant::now();
    while heard.lock().unwrap().len() < 4 && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(10));
    }
    let genuine: Vec<(String, Vec<u8>)> = heard.lock().unwrap().clone().into_iter().collect();
    assert!(!genuine.is_empty(), "heard nothing of the run on zenoh");
    eprintln!("genuine frames heard on {} services", genuine.len());
    let stranger = RunKey::generate().expect("random source");
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = || memas_tests::xorshift(&mut x);
    let mut put = 0usize;
    for k in 0..a.frames {
        let (key, wire) = &genuine[k % genuine.len()];
        if let Some(len) = a.long {
            if session.put(key.as_str(), vec![0xa5u8; len]).wait().is_ok() {
                put += 1;
            }
            if a.pace_us > 0 {
                std::thread::sleep(Duration::from_micros(a.pace_us));
            }
            continue;
        }
        let frame: Vec<u8> = match k % 4 {
            0 => (0..60).map(|_| next() as u8).collect(),
            1 => {
                let mut w = wire.clone();
                let b = next() as usize % (w.len() * 8);
                w[b / 8] ^= 1 << (b % 8);
                w
            }
            2 => {
                let (f, _) = split(wire).expect("a tagged frame");
                let mut w = Vec::new();
                stranger.seal_into(key, f, &mut w);
                w
            }
            _ => wire.clone(),
        };
        if session.put(key.as_str(), frame).wait().is_ok() {
            put += 1;
        }
        std::thread::sleep(Duration::from_micros(a.pace_us));
    }
    println!("{put}");
}

/// A sample as heard: its key and payload.
type Sample = (String, Vec<u8>);

/// Hold a token for every domain (of the first 8) and replay every heartbeat heard, for `d`;
/// the heartbeats replayed.
fn hide(session: &zenoh::Session, d: Duration) -> u64 {
    let _tokens: Vec<_> = (0..8)
        .map(|dom| {
            session
                .liveliness()
                .declare_token(format!("alive/{dom}/{}", session.zid()))
                .wait()
                .expect("zenoh liveliness token")
        })
        .collect();
    let heard: Arc<Mutex<Vec<Sample>>> = Arc::default();
    let _sub = {
        let heard = heard.clone();
        session
            .declare_subscriber("alive/*")
            .callback(move |s| {
                let mut h = heard.lock().unwrap();
                if h.len() < 4096 {
                    h.push((
                        s.key_expr().as_str().to_string(),
                        s.payload().to_bytes().into_owned(),
                    ));
                }
            })
            .wait()
            .expect("zenoh subscriber")
    };
    eprintln!("holding tokens for domains 0 … 7, replaying heartbeats");
    let t0 = Instant::now();
    let mut put = 0u64;
    while t0.elapsed() < d {
        let beats = heard.lock().unwrap().clone();
        if beats.is_empty() {
            std::thread::sleep(Duration::from_millis(10));
            continue;
        }
        for (key, wire) in &beats {
            if session.put(key.as_str(), wire.clone()).wait().is_ok() {
                put += 1;
            }
        }
        if put / 1000 != (put - beats.len() as u64) / 1000 {
            // the count so far, for whoever stops this process before it ends
            println!("{put}");
            use std::io::Write;
            let _ = std::io::stdout().flush();
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    put
}
