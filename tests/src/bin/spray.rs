//! A foreign process for the fault tests: joins a live run's iceoryx2 prefix and publishes
//! malformed frames (random bytes, truncated frames, a wrong protocol version, a wrong run id)
//! on one service or on every service of the run, in rounds (one frame per service per round,
//! `--pace-us` apart, so no per-connection queue overflows). Prints how many frame deliveries
//! reached a subscriber (a frame on a service with k subscribers counts k times): every one
//! must come back as a counted rejection.

use std::time::Duration;

use clap::Parser;
use memas_bus::codec::{encode, Header};
use memas_bus::ipc::{load_config, IpcTransport};
use memas_bus::messages::{Act, Kind};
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
    let mut t = IpcTransport::new(&cfg, &claimed, "intruder", a.agents, LoopTiming::default())
        .expect("node");
    let mut refused: Option<(usize, String)> = None;
    let run = u64::from_str_radix(&a.run_id, 16).expect("hex run id");
    let topics = if a.all {
        Topic::all(a.agents)
    } else {
        vec![Topic::Act(a.agent)]
    };
    let good = encode(
        &Header::new(run, a.agent, Kind::Act as u16, 0, 0),
        &Act { action: 2 },
    )
    .unwrap();
    let mut delivered = 0usize;
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut k = 0usize;
    'rounds: loop {
        for &topic in &topics {
            if k == a.frames {
                break 'rounds;
            }
            let frame: Vec<u8> = match k % 4 {
                0 => (0..40)
                    .map(|_| {
                        x ^= x << 13;
                        x ^= x >> 7;
                        x ^= x << 17;
                        x as u8
                    })
                    .collect(),
                1 => good[..20].to_vec(),
                2 => {
                    let mut f = good.clone();
                    f[4] = 0xee;
                    f
                }
                _ => encode(
                    &Header::new(run ^ 1, a.agent, Kind::Act as u16, 0, 0),
                    &Act { action: 2 },
                )
                .unwrap(),
            };
            match t.send_raw(topic, &frame) {
                Ok(n) => delivered += n,
                Err(e) => {
                    let r = refused.get_or_insert((0, e.to_string()));
                    r.0 += 1;
                }
            }
            k += 1;
        }
        std::thread::sleep(Duration::from_micros(a.pace_us));
    }
    if let Some((n, first)) = refused {
        eprintln!("{n} sends refused, the first: {first}");
    }
    println!("{delivered}");
}
