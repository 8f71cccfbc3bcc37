//! `memas echo` and `memas hz`: a live service of a launch, decoded (iceoryx2's own `iox2`
//! sees bytes only). The frames are read as an inspector reads them: without the run key, so
//! unchecked (docs/reliability.md, "Threat model").

use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use memas_bus::messages::decode_any;
use memas_bus::Topic;

use crate::Failure;

/// The service named `name` in a run of `agents` agents, or an error listing them, one per
/// line.
fn service(name: &str, agents: usize) -> Result<Topic, Failure> {
    let all = Topic::all(agents);
    all.iter()
        .copied()
        .find(|t| t.name() == name)
        .ok_or_else(|| {
            Failure::Config(format!(
                "no service {name:?} in this run (`memas echo RUN_DIR` lists them); its \
                 services:\n{}",
                service_lines(agents)
            ))
        })
}

/// The services of a run of `agents` agents, one per line.
fn service_lines(agents: usize) -> String {
    let names: Vec<String> = Topic::all(agents).iter().map(Topic::name).collect();
    names.join("\n")
}

/// `memas echo RUN_DIR` without a service: the run's services, one per line.
pub fn services(dir: &Path) -> Result<(), Failure> {
    let procs = crate::inspect::ps::processes(dir)?;
    println!("{}", service_lines(crate::inspect::ps::agents_of(&procs)));
    Ok(())
}

/// An inspector's node in the run of `dir` (kept alive by the caller) and its tap on the
/// service `name`.
fn open(
    dir: &Path,
    name: &str,
) -> Result<(memas_bus::ipc::IpcTransport, memas_bus::ipc::Latest), Failure> {
    let procs = crate::inspect::ps::processes(dir)?;
    let (mut t, agents) = crate::inspect::ps::observer(dir, &procs)?;
    let topic = service(name, agents)?;
    let tap = t.tap(&[topic]);
    if tap.watched() == 0 {
        return Err(Failure::Config(format!(
            "{}: the run has no live service {name} (has it ended?)",
            dir.display()
        )));
    }
    Ok((t, tap))
}

/// One frame as a line: where in the run, who sent it, what it says.
pub fn describe(frame: &[u8]) -> String {
    match decode_any(frame) {
        Ok((h, body)) => {
            let kind = memas_bus::Kind::from_u16(h.kind).map_or("?", |k| k.name());
            let body = serde_json::to_string(&body).unwrap_or_else(|e| format!("({e})"));
            format!(
                "mission {} step {} sender {} {kind}: {body}",
                h.mission, h.step, h.sender
            )
        }
        Err(e) => format!("undecodable ({e}): {} bytes", frame.len()),
    }
}

/// `memas echo RUN_DIR SERVICE`: print every frame published on SERVICE, decoded, until
/// `count` frames, `seconds` or Ctrl-C.
pub fn echo(dir: &Path, name: &str, count: Option<u64>, seconds: f64) -> Result<(), Failure> {
    let (_node, mut tap) = open(dir, name)?;
    eprintln!("{name}: frames as an inspector sees them (unchecked: it holds no run key)");
    let interrupted = crate::signals::interrupted();
    let t0 = Instant::now();
    let mut shown = 0u64;
    let mut o = std::io::stdout().lock();
    while t0.elapsed().as_secs_f64() < seconds
        && !interrupted.load(std::sync::atomic::Ordering::Relaxed)
    {
        for (_, f) in tap.drain() {
            if writeln!(o, "{}", describe(&f)).is_err() {
                return Ok(()); // a closed pipe: the reader has seen enough
            }
            shown += 1;
            if count.is_some_and(|c| shown >= c) {
                return Ok(());
            }
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    Ok(())
}

/// `memas hz RUN_DIR SERVICE`: frames per second on SERVICE and their mean size, a line a
/// second for `seconds` (or until Ctrl-C).
pub fn hz(dir: &Path, name: &str, seconds: f64) -> Result<(), Failure> {
    let (_node, mut tap) = open(dir, name)?;
    let interrupted = crate::signals::interrupted();
    let t0 = Instant::now();
    let mut o = std::io::stdout().lock();
    while t0.elapsed().as_secs_f64() < seconds
        && !interrupted.load(std::sync::atomic::Ordering::Relaxed)
    {
        let w0 = Instant::now();
        let (mut n, mut bytes) = (0u64, 0usize);
        while w0.elapsed() < Duration::from_secs(1) {
            for (_, f) in tap.drain() {
                n += 1;
                bytes += f.len();
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        let rate = n as f64 / w0.elapsed().as_secs_f64();
        let mean = bytes.checked_div(n as usize).unwrap_or(0);
        if writeln!(o, "{name}: {rate:.1} frames/s, {mean} bytes each").is_err() {
            return Ok(());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_unknown_service_is_named_and_the_services_listed_one_per_line() {
        let e = super::service("?", 1).unwrap_err().to_string();
        assert!(e.starts_with("no service \"?\" in this run"), "{e}");
        let lines: Vec<&str> = e.lines().skip(1).collect();
        assert!(lines.contains(&"sim/agent/0/obs"), "{e}");
        assert!(lines.iter().all(|l| !l.contains(", ")), "{e}");
        assert_eq!(
            super::service("sim/agent/0/obs", 1).unwrap().name(),
            "sim/agent/0/obs"
        );
    }
}
