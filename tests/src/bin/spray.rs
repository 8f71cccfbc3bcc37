//! A foreign process for the fault tests: joins a live run's iceoryx2 prefix and publishes
//! malformed frames (random bytes, truncated frames, a wrong protocol version, a wrong run id)
//! on one service. Prints how many frames reached a subscriber.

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
    /// The agent whose action service is sprayed.
    #[arg(long, default_value_t = 0)]
    agent: u32,
    #[arg(long, default_value_t = 40)]
    frames: usize,
}

fn main() {
    let a = Args::parse();
    let cfg = load_config(&a.iox_config, &a.run_id).expect("config");
    let mut t = IpcTransport::new(&cfg, "intruder", a.agents, LoopTiming::default()).expect("node");
    let run = u64::from_str_radix(&a.run_id, 16).expect("hex run id");
    let good = encode(
        &Header::new(run, a.agent, Kind::Act as u16, 0, 0),
        &Act { action: 2 },
    )
    .unwrap();
    let mut delivered = 0usize;
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    for k in 0..a.frames {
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
        match t.send_raw(Topic::Act(a.agent), &frame) {
            Ok(n) if n > 0 => delivered += 1,
            _ => {}
        }
        std::thread::sleep(Duration::from_millis(3));
    }
    println!("{delivered}");
}
