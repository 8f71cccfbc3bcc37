//! `memas launch --hosts HOSTS.toml` (issue 15): which processes of a run run in which iceoryx2
//! domain, and how the domains' bridges reach each other over zenoh. A host here is a domain of
//! its own on this machine (its own prefix and root path, so no shared memory crosses); zenoh
//! carries everything between them (`memas_bridge`). Every key is checked, and every
//! process of the run must be placed exactly once; errors name the file, the host and the key.
//!
//! ```toml
//! [zenoh]
//! config = "my-zenoh.json5"   # optional, relative to this file; default: the project's own
//!                              # broker-config/zenoh.json5 (built in: no multicast scouting)
//!
//! [[host]]
//! name = "a"
//! runs = ["world", "navigators"]
//! listen = ["tcp/127.0.0.1:0"]                  # port 0: a free port, chosen at launch
//!
//! [[host]]
//! name = "b"
//! runs = ["predators"]
//! connect = ["a"]                               # a host's name: its listen endpoints
//! ```
//!
//! Or every bridge meets the others through a zenoh router that many runs can share
//! (`memas router`; the run's namespace keeps each run's keys apart): `router =
//! ["tcp/HOST:7447"]` in `[zenoh]`, and no host listens or connects.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use memas_bus::messages::MAX_ECHOES;

use crate::Failure;

/// The file in a run folder's `config/` that keeps the hosts a run ran over.
pub const KEPT: &str = "hosts.json";

/// `launch/hosts/two-local.toml` of the source tree (the benchmarks' run over two domains).
pub fn shipped_two_local() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/hosts/two-local.toml"))
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    zenoh: ZenohSection,
    host: Vec<HostEntry>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ZenohSection {
    config: Option<PathBuf>,
    #[serde(default)]
    router: Vec<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct HostEntry {
    name: String,
    runs: Vec<String>,
    #[serde(default)]
    listen: Vec<String>,
    #[serde(default)]
    connect: Vec<String>,
    #[serde(default)]
    start: Vec<String>,
}

/// One domain of a run over hosts.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Host {
    pub name: String,
    /// zenoh endpoints its bridge listens on (a port 0 not yet chosen: [`Hosts::bind`]).
    pub listen: Vec<String>,
    /// Names of hosts (their listen endpoints) or endpoints its bridge connects to.
    pub connect: Vec<String>,
    /// The command that starts this host's share of the run (`memas join` on that machine,
    /// e.g. over ssh; `{memas}`: the path of the running `memas`); empty: the launcher starts
    /// the host's processes itself, on this machine.
    pub start: Vec<String>,
}

/// A run's hosts, read from a file: the domain of every process, and the zenoh settings.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Hosts {
    pub file: PathBuf,
    pub hosts: Vec<Host>,
    /// The domain of the world, then of each agent (navigators first).
    pub placement: Vec<usize>,
    /// The zenoh configuration every bridge starts from (resolved against the file's folder;
    /// `None`: the project's own, `memas_bridge::SHIPPED`).
    pub zenoh_config: Option<PathBuf>,
    /// `[zenoh] router`: the endpoints of a zenoh router (`memas router`) every bridge connects
    /// to as a client, which other runs may share; empty: the bridges meet as peers.
    pub router: Vec<String>,
}

impl Hosts {
    /// Read `path` for a run with `navigators` navigators and `predators` predators.
    pub fn load(path: &Path, navigators: usize, predators: usize) -> Result<Hosts, Failure> {
        let at = |m: String| Failure::Config(format!("{}: {m}", path.display()));
        let text = std::fs::read_to_string(path).map_err(|e| at(e.to_string()))?;
        let f: File = toml::from_str(&text).map_err(|e| at(e.to_string()))?;
        if f.host.is_empty() {
            return Err(at("no [[host]]".into()));
        }
        // host by host, its processes then its links (the first error a file has is the one
        // it is told)
        let labels: Vec<String> = std::iter::once("world".to_string())
            .chain((0..navigators).map(|i| format!("navigator-{i}")))
            .chain((0..predators).map(|i| format!("predator-{i}")))
            .collect();
        let mut placement: Vec<Option<usize>> = vec![None; labels.len()];
        for (d, h) in f.host.iter().enumerate() {
            let here = |m: String| at(format!("host {:?}: {m}", h.name));
            place(&f, d, navigators, &labels, &mut placement).map_err(here)?;
            check_links(&f, h).map_err(here)?;
        }
        let placement = placed(&f, &labels, &placement).map_err(at)?;
        for e in &f.zenoh.router {
            if !e.contains('/') || e.contains(['"', '\\']) {
                return Err(at(format!(
                    "[zenoh] router: {e:?} is no endpoint (tcp/HOST:PORT)"
                )));
            }
            memas_bridge::endpoint_supported(e)
                .map_err(|why| at(format!("[zenoh] router: {why}")))?;
        }
        let base = path.parent().unwrap_or(Path::new("."));
        // absolute: a resumed run reads it from wherever it is started; read and checked by
        // zenoh now, not when the bridges start
        let zenoh_config = match &f.zenoh.config {
            Some(c) => Some(zenoh_file(base, c).map_err(at)?),
            None => None,
        };
        let h = Hosts {
            file: path.to_path_buf(),
            hosts: f
                .host
                .into_iter()
                .map(|h| Host {
                    name: h.name,
                    listen: h.listen,
                    connect: h.connect,
                    start: h.start,
                })
                .collect(),
            placement,
            zenoh_config,
            router: f.zenoh.router,
        };
        // names, the first host's own, ports (what every source of hosts is checked for)
        h.validate(navigators, predators).map_err(at)?;
        Ok(h)
    }

    /// Choose a free port for every listen endpoint on port 0 (bound, read, released: the
    /// bridge binds it again at once).
    pub fn bind(&mut self) -> Result<(), Failure> {
        for h in &mut self.hosts {
            for e in &mut h.listen {
                // QUIC runs over UDP: its free port is a free UDP port
                let Some((proto, addr)) = ["tcp/", "quic/"]
                    .iter()
                    .find_map(|p| e.strip_prefix(p).map(|a| (*p, a)))
                else {
                    continue;
                };
                let Some(ip) = addr.strip_suffix(":0") else {
                    continue;
                };
                let ip = ip.trim_start_matches('[').trim_end_matches(']');
                let err = |err: std::io::Error| {
                    Failure::Io(format!("host {:?}: listen on {e}: {err}", h.name))
                };
                let port = if proto == "tcp/" {
                    std::net::TcpListener::bind((ip, 0)).and_then(|l| l.local_addr())
                } else {
                    std::net::UdpSocket::bind((ip, 0)).and_then(|l| l.local_addr())
                }
                .map_err(err)?
                .port();
                *e = if ip.contains(':') {
                    format!("{proto}[{ip}]:{port}")
                } else {
                    format!("{proto}{ip}:{port}")
                };
            }
        }
        Ok(())
    }

    /// The endpoints the bridge of domain `d` connects to: its `connect` entries, each host's
    /// name replaced by that host's listen endpoints.
    pub fn connect_of(&self, d: usize) -> Vec<String> {
        let mut v = Vec::new();
        for c in &self.hosts[d].connect {
            match self.hosts.iter().find(|h| &h.name == c) {
                Some(h) => v.extend(h.listen.iter().cloned()),
                None => v.push(c.clone()),
            }
        }
        v
    }

    /// The command of the bridge of domain `d` (the binary `bridge`), or `None` when nothing
    /// crosses that domain's border (a file of one host) and it needs none.
    pub fn bridge_command(
        &self,
        d: usize,
        bridge: &Path,
        run_id: &str,
        iox_config: &Path,
        navigators: usize,
    ) -> Option<std::process::Command> {
        let placement = memas_bridge::Placement {
            world: self.placement[0],
            agents: self.placement[1..].to_vec(),
            navigators,
        };
        if placement.crossing(d) == Default::default() {
            return None;
        }
        let mut c = std::process::Command::new(bridge);
        c.arg("--run-id")
            .arg(run_id)
            .arg("--iox-config")
            .arg(iox_config)
            .arg("--domain")
            .arg(d.to_string())
            .arg("--navigators")
            .arg(navigators.to_string())
            .arg("--placement")
            .arg(
                self.placement
                    .iter()
                    .map(|p| p.to_string())
                    .collect::<Vec<_>>()
                    .join(","),
            );
        if let Some(z) = &self.zenoh_config {
            c.arg("--zenoh-config").arg(z);
        }
        let names: Vec<&str> = self.hosts.iter().map(|h| h.name.as_str()).collect();
        c.arg("--host-names").arg(names.join(","));
        for e in &self.router {
            c.arg("--router").arg(e);
        }
        for e in &self.hosts[d].listen {
            c.arg("--listen").arg(e);
        }
        for e in self.connect_of(d) {
            c.arg("--connect").arg(e);
        }
        Some(c)
    }

    /// Keep these hosts (before [`Hosts::bind`]) in `path`, the run folder's
    /// `config/hosts.json`: `memas launch --resume` goes on over them.
    pub fn keep(&self, path: &Path) -> Result<(), Failure> {
        let bytes = serde_json::to_vec_pretty(self).map_err(|e| Failure::Io(e.to_string()))?;
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)
                .map_err(|e| Failure::Io(format!("{}: {e}", dir.display())))?;
        }
        crate::files::write_atomic(path, &bytes)
            .map_err(|e| Failure::Io(format!("{}: {e}", path.display())))
    }

    /// The hosts a run ran over, kept in its folder ([`Hosts::keep`]), checked against its
    /// scenario.
    pub fn kept(path: &Path, sc: &crate::scenario::Scenario) -> Result<Hosts, Failure> {
        let at = |m: String| Failure::Config(format!("{}: {m}", path.display()));
        let bytes = std::fs::read(path).map_err(|e| at(e.to_string()))?;
        let h: Hosts = serde_json::from_slice(&bytes).map_err(|e| at(e.to_string()))?;
        h.validate(sc.navigators, sc.predators).map_err(at)?;
        Ok(h)
    }

    /// The agents (indices, navigators first) on host `d`.
    pub fn agents_on(&self, d: usize) -> Vec<usize> {
        (0..self.placement.len().saturating_sub(1))
            .filter(|&i| self.placement[1 + i] == d)
            .collect()
    }

    /// Check what a hosts file guarantees, for hosts that did not come from one (kept in a run
    /// folder, or in a join's ticket): names of letters, digits and '-', each once; every
    /// process of a run of `navigators` + `predators` agents placed on a host, the world on
    /// the first, which the launcher runs itself; no joined host listening on port 0 (that
    /// port would be chosen on the launcher's machine).
    pub fn validate(&self, navigators: usize, predators: usize) -> Result<(), String> {
        // a heartbeat echoes every other host's newest nonce, and holds at most MAX_ECHOES
        if self.hosts.len() > MAX_ECHOES + 1 {
            return Err(format!(
                "{} hosts: a run spans at most {} (each bridge's heartbeat answers every other \
                 host's)",
                self.hosts.len(),
                MAX_ECHOES + 1
            ));
        }
        for (d, h) in self.hosts.iter().enumerate() {
            let name_ok = !h.name.is_empty()
                && h.name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-');
            if !name_ok {
                return Err(format!(
                    "host {:?}: a host's name is letters, digits and '-' (no spaces, not empty)",
                    h.name
                ));
            }
            if self.hosts[..d].iter().any(|o| o.name == h.name) {
                return Err(format!(
                    "host {:?}: two hosts have this name (hosts {} and {}); each needs its own",
                    h.name,
                    self.hosts[..d]
                        .iter()
                        .position(|o| o.name == h.name)
                        .expect("found")
                        + 1,
                    d + 1
                ));
            }
            if !h.start.is_empty() {
                if d == 0 {
                    return Err(format!(
                        "host {:?}: start: the first host is the launcher's own (it runs the \
                         world)",
                        h.name
                    ));
                }
                if let Some(e) = h.listen.iter().find(|e| e.ends_with(":0")) {
                    return Err(format!(
                        "host {:?}: listen {e:?}: a host started by its own command listens on \
                         a port given here (port 0 would be chosen on the launcher's machine)",
                        h.name
                    ));
                }
            }
        }
        let n = 1 + navigators + predators;
        if self.placement.len() != n || self.placement.iter().any(|&p| p >= self.hosts.len()) {
            return Err(format!(
                "places {} processes on {} hosts; the run has {n}",
                self.placement.len(),
                self.hosts.len()
            ));
        }
        if self.placement[0] != 0 {
            return Err("the world runs on the first host".into());
        }
        Ok(())
    }

    /// Is domain `d` started by a command of its own (`memas join`), not by the launcher?
    pub fn joined(&self, d: usize) -> bool {
        !self.hosts[d].start.is_empty()
    }

    /// The host name of the process at `index` in the placement (0: the world).
    pub fn host_of(&self, index: usize) -> &str {
        &self.hosts[self.placement[index]].name
    }
}

/// `memas router`: a zenoh router on `listen` until Ctrl-C or SIGTERM, which the bridges of
/// every run whose hosts file names it in `[zenoh] router` meet through.
pub fn router(zenoh_config: Option<&Path>, listen: &[String]) -> Result<(), Failure> {
    let stop = crate::signals::interrupted();
    memas_bridge::serve_router(zenoh_config, listen, &stop, |zid| {
        // the line a script or a test waits for
        println!("router {zid} listening on {}", listen.join(" "));
    })
    .map_err(|e| Failure::Config(e.to_string()))
}

/// Host `d`'s processes (its `runs`) put into `placement` (per process of `labels`: world,
/// navigators, predators), each on one host only.
fn place(
    f: &File,
    d: usize,
    navigators: usize,
    labels: &[String],
    placement: &mut [Option<usize>],
) -> Result<(), String> {
    let h = &f.host[d];
    for sel in &h.runs {
        let picked: Vec<usize> = match sel.as_str() {
            "navigators" => (1..=navigators).collect(),
            "predators" => (1 + navigators..labels.len()).collect(),
            one => labels.iter().position(|l| l == one).into_iter().collect(),
        };
        if picked.is_empty() && !matches!(sel.as_str(), "navigators" | "predators") {
            return Err(format!(
                "runs: {sel:?} is no process of this run (world, navigators, predators, \
                 navigator-N or predator-N)"
            ));
        }
        for p in picked {
            if let Some(o) = placement[p] {
                return Err(format!(
                    "runs: {} is already on host {:?}",
                    labels[p], f.host[o].name
                ));
            }
            placement[p] = Some(d);
        }
    }
    if !placement.contains(&Some(d)) {
        return Err("runs no process of this run".into());
    }
    Ok(())
}

/// Every process's host, once every host has placed its own: none left out, the world on the
/// first host.
fn placed(f: &File, labels: &[String], placement: &[Option<usize>]) -> Result<Vec<usize>, String> {
    let placement = placement
        .iter()
        .zip(labels)
        .map(|(p, l)| p.ok_or_else(|| format!("{l} is on no host (add it to a host's runs)")))
        .collect::<Result<Vec<_>, _>>()?;
    // the launcher's inspectors (`memas ps`, `top`, the node list it supervises) read the
    // world's domain, the first
    if placement[0] != 0 {
        return Err(format!(
            "the world runs on the first host ({:?}), not {:?}",
            f.host[0].name, f.host[placement[0]].name
        ));
    }
    Ok(placement)
}

/// A host's `listen` and `connect`: endpoints zenoh takes (or, to connect, another host of the
/// file), and none of their own when every bridge meets the others through a router.
fn check_links(f: &File, h: &HostEntry) -> Result<(), String> {
    for e in h.listen.iter().chain(&h.connect) {
        if e.contains(['"', '\\']) {
            return Err(format!("endpoint {e:?}"));
        }
    }
    for e in &h.listen {
        memas_bridge::endpoint_supported(e).map_err(|w| format!("listen: {w}"))?;
    }
    let links_of_its_own = !(h.listen.is_empty() && h.connect.is_empty());
    if !f.zenoh.router.is_empty() && links_of_its_own {
        return Err(
            "listen and connect: with [zenoh] router every bridge meets the others \
                    through the router, and listens and connects nowhere else"
                .into(),
        );
    }
    for c in &h.connect {
        if c.contains('/') {
            memas_bridge::endpoint_supported(c).map_err(|w| format!("connect: {w}"))?;
        }
        if !c.contains('/') && !f.host.iter().any(|o| &o.name == c) {
            return Err(format!(
                "connect: {c:?} is neither a host of this file nor an endpoint"
            ));
        }
    }
    Ok(())
}

/// `[zenoh] config = c`, relative to the hosts file's folder `base`: its absolute path, once
/// zenoh has read and checked it.
fn zenoh_file(base: &Path, c: &Path) -> Result<PathBuf, String> {
    let p = base.join(c);
    let p = std::fs::canonicalize(&p).map_err(|e| {
        format!(
            "[zenoh] config = {c:?}: {} (a path is relative to this file's folder; without the \
             key, the project's own settings are used): {e}",
            p.display()
        )
    })?;
    let none = memas_bridge::Links::Peer {
        listen: vec![],
        connect: vec![],
    };
    memas_bridge::zenoh_config(Some(&p), "000000000000", &none)
        .map_err(|e| format!("[zenoh] config: {e}"))?;
    Ok(p)
}

#[cfg(test)]
mod tests;
