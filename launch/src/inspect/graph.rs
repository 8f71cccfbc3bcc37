//! `memas graph RUN_DIR`: a live launch as a graph, what ROS 2's `rqt_graph` and dora's graph
//! show — its processes, its services, and on each service who publishes, who subscribes and
//! at what rate — as text, and as a picture (`--out FILE.svg|png`). Built from what the run
//! already shows an inspector: the run's iceoryx2 domains (one, or one per host of a run over
//! hosts), iceoryx2's node list, each service's ports, and a tap counting its frames (as
//! `memas hz`). An inspector holds no run key: it reads, unchecked, and never publishes.

use std::collections::HashMap;
use std::path::Path;
use std::time::{Duration, Instant};

use memas_bus::ipc::{list_nodes, IpcTransport};
use memas_bus::Topic;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::Failure;

/// A process of the graph: an iceoryx2 node alive in one of the run's domains.
#[derive(Debug, Clone, PartialEq)]
pub struct Process {
    pub name: String,
    /// The host (domain) it runs in, in a run over hosts.
    pub host: Option<String>,
    pub pid: Option<u32>,
}

/// A service of the graph in one domain, with who is on it and what it carried.
#[derive(Debug, Clone, PartialEq)]
pub struct Service {
    pub name: String,
    pub host: Option<String>,
    /// The processes with a publisher on it, one entry per port (named as [`Process::name`]).
    pub publishers: Vec<String>,
    pub subscribers: Vec<String>,
    pub frames_per_s: f64,
    pub mean_bytes: usize,
}

/// A live run as a graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    pub run_id: String,
    /// The seconds its rates were counted over.
    pub seconds: f64,
    pub processes: Vec<Process>,
    /// The services with a port on them (a publisher or a subscriber).
    pub services: Vec<Service>,
    /// How many of the run's services exist with no port on them (a predator's
    /// demonstration services, PTL's without PTL), left out of `services`.
    pub unused: usize,
}

/// One domain being watched: its host, the inspector's node there and its tap, and the
/// frames and bytes counted per service.
struct Watched {
    host: Option<String>,
    node: IpcTransport,
    tap: memas_bus::ipc::Latest,
    counts: HashMap<Topic, (u64, usize)>,
}

/// The graph of the live launch in `dir`, its rates counted over `seconds`.
pub fn graph(dir: &Path, seconds: f64) -> Result<Graph, Failure> {
    let procs = crate::inspect::ps::processes(dir)?;
    let agents = crate::inspect::ps::agents_of(&procs);
    let run_id = procs["run_id"].as_str().unwrap_or("").to_string();
    // (the name `ps::observer` gives this inspector's nodes)
    let me = format!("inspector-{}", std::process::id());
    let mut watched = Vec::new();
    for (d, host) in domains(dir) {
        let (mut node, _) = crate::inspect::ps::observer_in(dir, &procs, d)?;
        let tap = node.tap(&Topic::all(agents));
        watched.push(Watched {
            host,
            node,
            tap,
            counts: HashMap::new(),
        });
    }
    if watched.iter().all(|w| w.tap.watched() == 0) {
        return Err(Failure::Config(format!(
            "{}: the run has no live service (has it ended? `memas ps` says)",
            dir.display()
        )));
    }
    let interrupted = crate::signals::interrupted();
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < seconds
        && !interrupted.load(std::sync::atomic::Ordering::Relaxed)
    {
        for w in &mut watched {
            for (t, f) in w.tap.drain() {
                let c = w.counts.entry(t).or_default();
                *c = (c.0 + 1, c.1 + f.len());
            }
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    let counted = t0.elapsed().as_secs_f64().max(1e-9);
    let mut g = Graph {
        run_id,
        seconds: counted,
        processes: Vec::new(),
        services: Vec::new(),
        unused: 0,
    };
    for w in &watched {
        let nodes = list_nodes(w.node.config(), false).unwrap_or_default();
        let name_of = |id: &String| {
            nodes
                .iter()
                .find(|n| &n.id == id)
                .map_or_else(|| format!("node {id}"), |n| n.name.clone())
        };
        g.processes.extend(
            nodes
                .iter()
                .filter(|n| n.alive && n.name != me)
                .map(|n| Process {
                    name: n.name.clone(),
                    host: w.host.clone(),
                    pid: n.pid,
                }),
        );
        for p in w.tap.ports() {
            if p.publishers.is_empty() && p.subscribers.is_empty() {
                g.unused += 1;
                continue;
            }
            let (n, bytes) = w.counts.get(&p.topic).copied().unwrap_or_default();
            let mut publishers: Vec<String> = p.publishers.iter().map(name_of).collect();
            let mut subscribers: Vec<String> = p.subscribers.iter().map(name_of).collect();
            publishers.sort_by_key(|n| rank(n));
            subscribers.sort_by_key(|n| rank(n));
            g.services.push(Service {
                name: p.topic.name(),
                host: w.host.clone(),
                publishers,
                subscribers,
                frames_per_s: n as f64 / counted,
                mean_bytes: bytes.checked_div(n as usize).unwrap_or(0),
            });
        }
    }
    g.processes.sort_by_key(|p| (p.host.clone(), rank(&p.name)));
    Ok(g)
}

/// The run's iceoryx2 domains: one per host of a run over hosts (`config/hosts.json`), named
/// by its host; else the run's one domain.
fn domains(dir: &Path) -> Vec<(usize, Option<String>)> {
    let kept = dir.join("config").join(crate::run::hosts::KEPT);
    crate::files::read_json(&kept)
        .and_then(|v| serde_json::from_value::<crate::run::hosts::Hosts>(v).ok())
        .map(|h| {
            h.hosts
                .into_iter()
                .map(|x| Some(x.name))
                .enumerate()
                .collect()
        })
        .filter(|v: &Vec<_>| !v.is_empty())
        .unwrap_or_else(|| vec![(0, None)])
}

/// Where a process sorts: the world, the navigators, the predators (by index), then the rest
/// (bridges, inspectors) by name.
fn rank(name: &str) -> (u8, u64, String) {
    let index = |p: &str| name.strip_prefix(p).and_then(|i| i.parse::<u64>().ok());
    match (name, index("navigator-"), index("predator-")) {
        ("world", _, _) => (0, 0, String::new()),
        (_, Some(i), _) => (1, i, String::new()),
        (_, _, Some(i)) => (2, i, String::new()),
        _ => (3, 0, name.to_string()),
    }
}

/// `name@host` in a run over hosts, else `name`.
fn at(name: &str, host: &Option<String>) -> String {
    match host {
        Some(h) => format!("{name}@{h}"),
        None => name.to_string(),
    }
}

/// A list of process names with repeats counted: `world, navigator-0 ×2`.
fn names(v: &[String]) -> String {
    let mut out: Vec<(String, usize)> = Vec::new();
    for n in v {
        match out.iter_mut().find(|(m, _)| m == n) {
            Some(e) => e.1 += 1,
            None => out.push((n.clone(), 1)),
        }
    }
    if out.is_empty() {
        return "-".into();
    }
    out.iter()
        .map(|(n, k)| {
            if *k > 1 {
                format!("{n} ×{k}")
            } else {
                n.clone()
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The graph as text: the processes, then a line per service with its rate, its frames'
/// mean size, its publishers and its subscribers.
pub fn text(g: &Graph) -> String {
    let mut s = format!(
        "run {}: {} processes, {} services in use{}; rates over {:.1} s\n\nPROCESS{}\n",
        g.run_id,
        g.processes.len(),
        g.services.len(),
        if g.unused > 0 {
            format!(" ({} more with no port on them)", g.unused)
        } else {
            String::new()
        },
        g.seconds,
        if g.processes.iter().any(|p| p.host.is_some()) {
            " (@host)"
        } else {
            ""
        }
    );
    for p in &g.processes {
        let pid = p.pid.map_or("-".into(), |p| p.to_string());
        s.push_str(&format!("  {:<24} pid {pid}\n", at(&p.name, &p.host)));
    }
    let w = g
        .services
        .iter()
        .map(|x| at(&x.name, &x.host).len())
        .max()
        .unwrap_or(7)
        .max(7);
    s.push_str(&format!(
        "\n{:<w$}  {:>9}  {:>6}  PUBLISHERS -> SUBSCRIBERS\n",
        "SERVICE", "FRAMES/S", "BYTES"
    ));
    for x in &g.services {
        s.push_str(&format!(
            "{:<w$}  {:>9.1}  {:>6}  {} -> {}\n",
            at(&x.name, &x.host),
            x.frames_per_s,
            x.mean_bytes,
            names(&x.publishers),
            names(&x.subscribers)
        ));
    }
    s
}

const ROW: i32 = 24;
const TOP: i32 = 56;
const BOX_W: i32 = 190;
const SERVICE_W: i32 = 300;
const GAP: i32 = 170;

/// The picture's size: three columns (publishers, services, subscribers), a row each.
fn size(g: &Graph) -> (u32, u32) {
    let rows = g.processes.len().max(g.services.len()).max(1) as i32;
    (
        (2 * BOX_W + SERVICE_W + 2 * GAP + 40) as u32,
        (TOP + rows * ROW + 30) as u32,
    )
}

/// The graph drawn: the processes on the left (as publishers) and again on the right (as
/// subscribers), the services in the middle with their rates, a line from each publisher
/// to its service and from the service to each subscriber.
fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, g: &Graph) -> Result<(), String> {
    draw_graph(&root, g).map_err(|e| e.to_string())
}

fn draw_graph<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    g: &Graph,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (w, _) = size(g);
    let font = ("sans-serif", 14).into_font();
    let small = ("sans-serif", 12).into_font();
    root.draw(&Text::new(
        format!(
            "run {}: who publishes (left) on which service (middle, frames/s) to whom (right); {:.1} s",
            g.run_id, g.seconds
        ),
        (20, 10),
        ("sans-serif", 16).into_font(),
    ))?;
    root.draw(&Text::new(
        "blue: observations, red: actions, green: demonstrations, grey: status, purple: \
         shared (reports, control, PTL); the arrow at each subscriber"
            .to_string(),
        (20, 32),
        small.clone(),
    ))?;
    let (left, mid, right) = (20, 20 + BOX_W + GAP, w as i32 - 20 - BOX_W);
    let centre = |k: usize, n: usize| {
        let rows = g.processes.len().max(g.services.len()).max(1);
        // each column spread over the same height
        TOP + ((k as f64 + 0.5) * rows as f64 / n as f64 * ROW as f64) as i32
    };
    let proc_y: HashMap<String, i32> = g
        .processes
        .iter()
        .enumerate()
        .map(|(k, p)| (at(&p.name, &p.host), centre(k, g.processes.len())))
        .collect();
    for (k, x) in g.services.iter().enumerate() {
        let y = centre(k, g.services.len());
        let colour = colour_of(&x.name);
        for p in &x.publishers {
            if let Some(&py) = proc_y.get(&at(p, &x.host)) {
                root.draw(&PathElement::new(
                    vec![(left + BOX_W, py), (mid, y)],
                    colour.mix(0.45).stroke_width(1),
                ))?;
            }
        }
        for p in &x.subscribers {
            if let Some(&py) = proc_y.get(&at(p, &x.host)) {
                root.draw(&PathElement::new(
                    vec![(mid + SERVICE_W, y), (right, py)],
                    colour.mix(0.45).stroke_width(1),
                ))?;
                // the arrow's head at the subscriber
                root.draw(&Polygon::new(
                    vec![(right, py), (right - 7, py - 4), (right - 7, py + 4)],
                    colour.mix(0.8).filled(),
                ))?;
            }
        }
        root.draw(&Rectangle::new(
            [(mid, y - ROW / 2 + 3), (mid + SERVICE_W, y + ROW / 2 - 3)],
            colour.mix(0.15).filled(),
        ))?;
        root.draw(&Text::new(
            format!("{}  {:.1}/s", at(&x.name, &x.host), x.frames_per_s),
            (mid + 6, y - 7),
            small.clone(),
        ))?;
    }
    for p in &g.processes {
        let y = proc_y[&at(&p.name, &p.host)];
        for x in [left, right] {
            root.draw(&Rectangle::new(
                [(x, y - ROW / 2 + 2), (x + BOX_W, y + ROW / 2 - 2)],
                RGBColor(230, 236, 245).filled(),
            ))?;
            root.draw(&Text::new(
                at(&p.name, &p.host),
                (x + 8, y - 8),
                font.clone(),
            ))?;
        }
    }
    Ok(())
}

/// A service's colour by its kind (observations, actions, demonstrations, status, shared).
fn colour_of(service: &str) -> RGBColor {
    let last = service.rsplit('/').next().unwrap_or("");
    match last {
        "obs" => RGBColor(31, 119, 180),
        "act" => RGBColor(214, 39, 40),
        "demo_req" | "demo" => RGBColor(44, 160, 44),
        "status" => RGBColor(127, 127, 127),
        _ => RGBColor(148, 103, 189),
    }
}

/// Write the graph's picture to `out` (.svg or .png), atomically.
pub fn picture(g: &Graph, out: &Path) -> Result<(), Failure> {
    let ext = out
        .extension()
        .and_then(|x| x.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    crate::report::plot::ensure_font().map_err(Failure::Io)?;
    match ext.as_str() {
        "svg" => {
            let svg = crate::report::plot::svg_string(size(g), |root| draw(root, g))
                .map_err(Failure::Io)?;
            crate::files::write_atomic(out, svg.as_bytes())
                .map_err(|e| Failure::Io(format!("--out {}: {e}", out.display())))
        }
        "png" => {
            crate::report::plot::write_png(out, size(g), |root| draw(root, g)).map_err(Failure::Io)
        }
        _ => Err(Failure::Config(format!(
            "--out {}: the file must end in .svg or .png",
            out.display()
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn service(name: &str, publishers: &[&str], subscribers: &[&str]) -> Service {
        Service {
            name: name.into(),
            host: None,
            publishers: publishers.iter().map(|s| s.to_string()).collect(),
            subscribers: subscribers.iter().map(|s| s.to_string()).collect(),
            frames_per_s: 12.5,
            mean_bytes: 300,
        }
    }

    #[test]
    fn the_text_names_every_service_with_its_rate_publishers_and_subscribers() {
        let g = Graph {
            run_id: "r".into(),
            seconds: 2.0,
            processes: vec![Process {
                name: "world".into(),
                host: None,
                pid: Some(7),
            }],
            services: vec![
                service("sim/agent/0/obs", &["world"], &["navigator-0"]),
                service(
                    "sim/reports",
                    &["navigator-0", "world"],
                    &["world", "world"],
                ),
            ],
            unused: 3,
        };
        let t = text(&g);
        assert!(
            t.contains("1 processes, 2 services in use (3 more with no port on them)"),
            "{t}"
        );
        assert!(t.contains("world                    pid 7"), "{t}");
        let obs = t
            .lines()
            .find(|l| l.starts_with("sim/agent/0/obs"))
            .unwrap();
        assert!(obs.ends_with("12.5     300  world -> navigator-0"), "{obs}");
        let rep = t.lines().find(|l| l.starts_with("sim/reports")).unwrap();
        assert!(rep.ends_with("navigator-0, world -> world ×2"), "{rep}");
    }

    #[test]
    fn processes_sort_world_navigators_predators_then_the_rest() {
        let mut v = [
            "predator-0",
            "inspector-9",
            "navigator-10",
            "world",
            "navigator-2",
        ];
        v.sort_by_key(|n| rank(n));
        assert_eq!(
            v,
            [
                "world",
                "navigator-2",
                "navigator-10",
                "predator-0",
                "inspector-9"
            ]
        );
    }
}
