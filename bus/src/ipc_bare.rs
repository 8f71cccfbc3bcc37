//! The floor the transport is measured against (`memas bench ipc`, issue 17): a minimal
//! iceoryx2 round trip between two processes with nothing of ours around it — an 8-byte
//! sample published and notified, the peer blocked on its listener, receive, answer the same
//! way. No WaitSet, no tick, no tags, no drains of services that did not fire.
//!
//! And the floors under that one ([`os`]): the operating system's own wake-ups, a Unix-datagram
//! ping-pong between two processes with no iceoryx2 at all (the wake-up iceoryx2's events use),
//! and a pipe's, within a few per cent of a futex.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::ipc::Config;
use crate::transport::BusError;

fn err(what: &str, e: impl std::fmt::Debug) -> BusError {
    BusError::Ipc(format!("bare {what}: {e:?}"))
}

/// One side's ends: it publishes on `send`, hears on `recv`.
struct Ends {
    _node: iceoryx2::node::Node<ipc::Service>,
    publisher: Publisher<ipc::Service, u64, ()>,
    notifier: Notifier<ipc::Service>,
    subscriber: Subscriber<ipc::Service, u64, ()>,
    listener: Listener<ipc::Service>,
}

fn ends(cfg: &Config, tag: &str, send: &str, recv: &str) -> Result<Ends, BusError> {
    let node = NodeBuilder::new()
        .config(cfg)
        .create::<ipc::Service>()
        .map_err(|e| err("node", e))?;
    let name = |s: &str| -> Result<ServiceName, BusError> {
        ServiceName::new(&format!("bench/bare/{tag}/{s}")).map_err(|e| err("name", e))
    };
    let ps = |s: &str| {
        node.service_builder(&name(s)?)
            .publish_subscribe::<u64>()
            .open_or_create()
            .map_err(|e| err("service", e))
    };
    let ev = |s: &str| {
        node.service_builder(&name(s)?)
            .event()
            .event_id_max_value(crate::ipc::EVENT_ID_MAX)
            .open_or_create()
            .map_err(|e| err("event", e))
    };
    let (out, out_ev, inp, inp_ev) = (ps(send)?, ev(send)?, ps(recv)?, ev(recv)?);
    Ok(Ends {
        publisher: out
            .publisher_builder()
            .create()
            .map_err(|e| err("publisher", e))?,
        notifier: out_ev
            .notifier_builder()
            .create()
            .map_err(|e| err("notifier", e))?,
        subscriber: inp
            .subscriber_builder()
            .create()
            .map_err(|e| err("subscriber", e))?,
        listener: inp_ev
            .listener_builder()
            .create()
            .map_err(|e| err("listener", e))?,
        _node: node,
    })
}

impl Ends {
    /// Publish `v` and notify; the number of subscribers reached.
    fn send(&self, v: u64) -> Result<usize, BusError> {
        let n = self
            .publisher
            .loan_uninit()
            .map_err(|e| err("loan", e))?
            .write_payload(v)
            .send()
            .map_err(|e| err("send", e))?;
        self.notifier.notify().map_err(|e| err("notify", e))?;
        Ok(n)
    }

    /// Block on the listener (at most `timeout`), then take what arrived.
    fn wait(&self, timeout: Duration) -> Result<Vec<u64>, BusError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map_err(|e| err("wait", e))?;
        let mut got = Vec::new();
        while let Some(s) = self.subscriber.receive().map_err(|e| err("receive", e))? {
            got.push(*s.payload());
        }
        Ok(got)
    }
}

/// The value that tells the echo to stop.
const STOP: u64 = u64::MAX;

/// The leader: `rounds` round trips to one [`echo`] of the same `tag`; each one's time in µs.
pub fn leader(cfg: &Config, tag: &str, rounds: usize) -> Result<Vec<f32>, BusError> {
    let e = ends(cfg, tag, "ping", "pong")?;
    // wait for the echo: its subscriber and its first answer
    let t0 = Instant::now();
    loop {
        if e.send(0)? > 0 && !e.wait(Duration::from_millis(100))?.is_empty() {
            break;
        }
        if t0.elapsed() > Duration::from_secs(30) {
            return Err(BusError::Ipc("bare echo: no answer in 30 s".into()));
        }
    }
    let mut lat = Vec::with_capacity(rounds);
    for r in 1..=rounds as u64 {
        let t = Instant::now();
        e.send(r)?;
        loop {
            let got = e.wait(Duration::from_secs(5))?;
            if got.contains(&r) {
                break;
            }
            if t.elapsed() > Duration::from_secs(5) {
                return Err(BusError::Ipc(format!("bare echo: round {r} unanswered")));
            }
        }
        lat.push(t.elapsed().as_secs_f32() * 1e6);
    }
    e.send(STOP)?;
    Ok(lat)
}

/// The echo: answer every ping with the same value until told to stop (or a minute of
/// silence).
pub fn echo(cfg: &Config, tag: &str) -> Result<(), BusError> {
    let e = ends(cfg, tag, "pong", "ping")?;
    let mut quiet = Instant::now();
    loop {
        for v in e.wait(Duration::from_secs(1))? {
            if v == STOP {
                return Ok(());
            }
            e.send(v)?;
            quiet = Instant::now();
        }
        if quiet.elapsed() > Duration::from_secs(60) {
            return Err(BusError::Ipc("bare echo: no ping for a minute".into()));
        }
    }
}

/// The operating system's floor under iceoryx2's: an 8-byte Unix-datagram ping-pong between
/// two processes over connected sockets (as iceoryx2's notifier sends), each blocked in
/// `recv` — the socket wake-up iceoryx2's listener blocks on, with no shared memory, no
/// iceoryx2 and nothing of ours. What one process waking another by a datagram costs on this
/// machine (its scheduler, its mitigations on every kernel entry). [`pipe_leader`] measures
/// a cheaper one, a pipe's.
pub mod os {
    use std::os::unix::net::UnixDatagram;
    use std::path::Path;
    use std::time::{Duration, Instant};

    use super::STOP;
    use crate::transport::BusError;

    fn err(what: &str, e: std::io::Error) -> BusError {
        BusError::Ipc(format!("os floor {what}: {e}"))
    }

    /// A socket bound at `dir/name`, reading with `timeout`.
    fn bound(dir: &Path, name: &str, timeout: Duration) -> Result<UnixDatagram, BusError> {
        let path = dir.join(name);
        let _ = std::fs::remove_file(&path);
        let s =
            UnixDatagram::bind(&path).map_err(|e| err(&format!("bind {}", path.display()), e))?;
        s.set_read_timeout(Some(timeout))
            .map_err(|e| err("timeout", e))?;
        Ok(s)
    }

    /// One value received, or `None` when the read timed out.
    fn recv(s: &UnixDatagram) -> Result<Option<u64>, BusError> {
        let mut b = [0u8; 8];
        match s.recv(&mut b) {
            Ok(8) => Ok(Some(u64::from_le_bytes(b))),
            Ok(n) => Err(BusError::Ipc(format!("os floor: a datagram of {n} bytes"))),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Ok(None)
            }
            Err(e) => Err(err("recv", e)),
        }
    }

    /// The leader: `rounds` round trips to the [`echo`] in `dir`; each one's time in µs.
    pub fn leader(dir: &Path, rounds: usize) -> Result<Vec<f32>, BusError> {
        let s = bound(dir, "leader.sock", Duration::from_millis(100))?;
        let peer = dir.join("echo.sock");
        // wait for the echo: its socket bound, and its first answer
        let t0 = Instant::now();
        while s.send_to(&0u64.to_le_bytes(), &peer).is_err() || recv(&s)?.is_none() {
            if t0.elapsed() > Duration::from_secs(30) {
                return Err(BusError::Ipc("os floor echo: no answer in 30 s".into()));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        // from here on connected, as iceoryx2's notifier is: no path looked up per datagram
        s.connect(&peer).map_err(|e| err("connect", e))?;
        let send = |v: u64| s.send(&v.to_le_bytes());
        s.set_read_timeout(Some(Duration::from_secs(5)))
            .map_err(|e| err("timeout", e))?;
        let mut lat = Vec::with_capacity(rounds);
        for r in 1..=rounds as u64 {
            let t = Instant::now();
            send(r).map_err(|e| err("send", e))?;
            // answers to the handshake's repeated pings may still be queued: skip them
            loop {
                match recv(&s)? {
                    Some(v) if v == r => break,
                    Some(_) => {}
                    None => {
                        return Err(BusError::Ipc(format!(
                            "os floor echo: round {r} unanswered"
                        )))
                    }
                }
            }
            lat.push(t.elapsed().as_secs_f32() * 1e6);
        }
        send(STOP).map_err(|e| err("send", e))?;
        Ok(lat)
    }

    /// The echo: answer every value with itself until told to stop (or a minute of silence).
    pub fn echo(dir: &Path) -> Result<(), BusError> {
        let s = bound(dir, "echo.sock", Duration::from_secs(60))?;
        let peer = dir.join("leader.sock");
        let mut connected = false;
        loop {
            match recv(&s)? {
                Some(STOP) => return Ok(()),
                Some(v) => {
                    // the leader is bound once it pings: connect at its first ping
                    if !connected {
                        s.connect(&peer).map_err(|e| err("connect", e))?;
                        connected = true;
                    }
                    s.send(&v.to_le_bytes()).map_err(|e| err("send", e))?;
                }
                None => return Err(BusError::Ipc("os floor echo: no ping for a minute".into())),
            }
        }
    }

    /// The leader of the pipe floor: `rounds` round trips of an 8-byte value written to `to`
    /// and read back from `from`, the two ends of a [`pipe_echo`]'s standard input and
    /// output; each one's time in µs. A pipe's wake-up comes within a few per cent of a
    /// futex's, the kernel's cheapest, so this is a floor under any transport between two
    /// processes that sleeps to wait, iceoryx2's Unix-datagram events among them. A read
    /// blocks until the echo answers or its output closes, so the caller bounds the time (a
    /// stopped echo would hold it forever): `memas bench ipc` kills an echo that overruns.
    pub fn pipe_leader(
        to: &mut impl std::io::Write,
        from: &mut impl std::io::Read,
        rounds: usize,
    ) -> Result<Vec<f32>, BusError> {
        let mut lat = Vec::with_capacity(rounds);
        let mut b = [0u8; 8];
        for r in 1..=rounds as u64 {
            let t = Instant::now();
            to.write_all(&r.to_le_bytes())
                .map_err(|e| err("pipe write", e))?;
            from.read_exact(&mut b).map_err(|e| {
                err(
                    "pipe read (the echo is gone, or was killed for overrunning)",
                    e,
                )
            })?;
            if u64::from_le_bytes(b) != r {
                return Err(BusError::Ipc(format!(
                    "pipe floor: round {r} answered with {}",
                    u64::from_le_bytes(b)
                )));
            }
            lat.push(t.elapsed().as_secs_f32() * 1e6);
        }
        to.write_all(&STOP.to_le_bytes())
            .map_err(|e| err("pipe write", e))?;
        Ok(lat)
    }

    /// The echo of the pipe floor: answer every 8-byte value on standard input with itself on
    /// standard output, unbuffered, until told to stop or the input closes.
    pub fn pipe_echo() -> Result<(), BusError> {
        use std::io::{Read, Write};
        use std::os::fd::AsFd;
        // the descriptors themselves: std's stdout buffers by line, so a value with a
        // newline byte in it would cost a second write
        let file = |fd: std::os::fd::BorrowedFd<'_>| -> Result<std::fs::File, BusError> {
            Ok(fd
                .try_clone_to_owned()
                .map_err(|e| err("pipe descriptor", e))?
                .into())
        };
        let (mut input, mut output) = (
            file(std::io::stdin().as_fd())?,
            file(std::io::stdout().as_fd())?,
        );
        let mut b = [0u8; 8];
        loop {
            match input.read_exact(&mut b) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(()),
                Err(e) => return Err(err("pipe read", e)),
            }
            if u64::from_le_bytes(b) == STOP {
                return Ok(());
            }
            output.write_all(&b).map_err(|e| err("pipe write", e))?;
        }
    }
}
