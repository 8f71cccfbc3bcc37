//! A bridge's zenoh configuration (the run's namespace, its endpoints, the project's own
//! settings unless a file names others) and `memas router`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use zenoh::Wait;

use memas_bus::transport::BusError;

/// The zenoh namespace of a run: every key of its bridges lives under it.
pub fn namespace(run_id: &str) -> String {
    format!("memas/{run_id}")
}

/// How a bridge meets the others of its run on zenoh.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Links {
    /// As a peer: it listens on `listen` and connects to `connect` (the hosts file's endpoints).
    Peer {
        listen: Vec<String>,
        connect: Vec<String>,
    },
    /// As a client of the zenoh routers at these endpoints ([`serve_router`]), which many runs
    /// may share: it listens nowhere.
    Router(Vec<String>),
}

/// A zenoh configuration for one bridge of run `run_id`: the file `base` (JSON5, every key
/// checked by zenoh; `None`: the project's own, [`SHIPPED`]), the run's namespace, and how this bridge meets
/// the others ([`Links`]). Errors name the file or the endpoint.
pub fn zenoh_config(
    base: Option<&std::path::Path>,
    run_id: &str,
    links: &Links,
) -> Result<zenoh::Config, BusError> {
    let mut cfg = base_config(base)?;
    set_json5(&mut cfg, "namespace", format!("\"{}\"", namespace(run_id)))?;
    match links {
        Links::Peer { listen, connect } => {
            endpoints_supported(listen)?;
            endpoints_supported(connect)?;
            // always: zenoh's default would listen on every interface
            set_json5(&mut cfg, "listen/endpoints", serde_json_list(listen))?;
            if !connect.is_empty() {
                set_json5(&mut cfg, "connect/endpoints", serde_json_list(connect))?;
            }
        }
        Links::Router(routers) => {
            if routers.is_empty() {
                return Err(BusError::Config("no router endpoint".into()));
            }
            endpoints_supported(routers)?;
            set_json5(&mut cfg, "mode", "\"client\"".into())?;
            set_json5(&mut cfg, "listen/endpoints", "[]".into())?;
            set_json5(&mut cfg, "connect/endpoints", serde_json_list(routers))?;
        }
    }
    Ok(cfg)
}

/// A zenoh router that the bridges of many runs can share (`[zenoh] router` in a hosts file):
/// every bridge connects to it as a client, and zenoh routes each run's keys, under the run's
/// own namespace, between that run's bridges only. It starts from the file `base` (its mode
/// set to `router`) and listens on `listen`; it runs until `stop` is set, then closes.
pub fn serve_router(
    base: Option<&std::path::Path>,
    listen: &[String],
    stop: &AtomicBool,
    on_up: impl FnOnce(&str),
) -> Result<(), BusError> {
    if listen.is_empty() {
        return Err(BusError::Config(
            "a router listens on at least one endpoint (--listen tcp/HOST:PORT)".into(),
        ));
    }
    endpoints_supported(listen)?;
    let mut cfg = base_config(base)?;
    set_json5(&mut cfg, "mode", "\"router\"".into())?;
    set_json5(&mut cfg, "listen/endpoints", serde_json_list(listen))?;
    let session = zenoh::open(cfg)
        .wait()
        .map_err(|e| BusError::Config(format!("zenoh router on {listen:?}: {e}")))?;
    on_up(&session.zid().to_string());
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(50));
    }
    session
        .close()
        .wait()
        .map_err(|e| BusError::Config(format!("zenoh router close: {e}")))
}

/// Does this build carry an encrypted zenoh transport: QUIC, TLS 1.3 with certificates
/// (`quic/HOST:PORT` endpoints, and mutual TLS for `memas router`; the cargo feature
/// `memas-bridge/tls`)?
pub const TLS: bool = cfg!(feature = "tls");

/// An endpoint this build can use: `Err` says why not, before any session is opened. zenoh's
/// `tls/` link is refused in every build: in zenoh 1.10.2 it reads and writes one rustls
/// stream from two tasks at once, which rustls does not support (eclipse-zenoh/zenoh#2557), and
/// runs over it stalled here 3 times out of 3 (docs/reliability.md); `quic/` carries the same
/// TLS 1.3 on streams of its own.
pub fn endpoint_supported(e: &str) -> Result<(), String> {
    if e.starts_with("tls/") {
        return Err(format!(
            "{e}: zenoh's tls/ link is unsound in zenoh 1.10.2 (eclipse-zenoh/zenoh#2557: runs \
             over it stall); use quic/ (TLS 1.3 over QUIC), in a build with `--features \
             memas-bridge/tls`"
        ));
    }
    if e.starts_with("quic/") && !TLS {
        return Err(format!(
            "{e}: this build has no QUIC (TLS 1.3) transport (build with `cargo build --release \
             --features memas-bridge/tls`)"
        ));
    }
    // PROTOCOL/HOST:PORT, checked here because zenoh says only "invalid port value" when the
    // session opens, after the run has started, naming neither the endpoint nor its host
    let address = e.split_once('/').map(|(_, a)| a).unwrap_or("");
    let address = address.split(['?', '#']).next().unwrap_or("");
    match address.rsplit_once(':') {
        Some((_, port)) if port.ends_with(']') => Err(format!(
            "{e}: no port (an IPv6 address is written [ADDRESS]:PORT)"
        )),
        Some((_, port)) if !port.is_empty() && port.parse::<u16>().is_err() => {
            Err(format!("{e}: port {port:?} is no port (0 … 65535)"))
        }
        Some(("", _)) => Err(format!("{e}: no host before the port (PROTOCOL/HOST:PORT)")),
        Some((_, port)) if !port.is_empty() => Ok(()),
        _ => Err(format!("{e}: no PROTOCOL/HOST:PORT")),
    }
}

/// zenoh's error text without the source location it appends (` at /…/src/lib.rs:62.`), which
/// says nothing to a user.
pub(crate) fn zenoh_words(e: impl std::fmt::Display) -> String {
    let s = e.to_string();
    match s.find(" at /") {
        Some(i) if s[i..].contains(".rs:") => s[..i].to_string(),
        _ => s,
    }
}

fn endpoints_supported(v: &[String]) -> Result<(), BusError> {
    v.iter()
        .try_for_each(|e| endpoint_supported(e))
        .map_err(BusError::Config)
}

/// The project's own zenoh settings (`broker-config/zenoh.json5`, built in): what a bridge or a
/// router starts from when no file is named — never zenoh's defaults, which scout for peers by
/// multicast on every interface (issue 29).
pub const SHIPPED: &str = include_str!("../../../broker-config/zenoh.json5");

/// The zenoh configuration in the file `base` (JSON5, every key checked by zenoh; the error
/// names the file), or [`SHIPPED`].
fn base_config(base: Option<&std::path::Path>) -> Result<zenoh::Config, BusError> {
    match base {
        Some(p) => zenoh::Config::from_file(p)
            .map_err(|e| BusError::Config(format!("{}: {}", p.display(), zenoh_words(e)))),
        None => zenoh::Config::from_json5(SHIPPED)
            .map_err(|e| BusError::Config(format!("broker-config/zenoh.json5 (built in): {e}"))),
    }
}

/// Set `key` of `cfg` to the JSON5 value `v`; the error names both.
fn set_json5(cfg: &mut zenoh::Config, key: &str, v: String) -> Result<(), BusError> {
    cfg.insert_json5(key, &v)
        .map_err(|e| BusError::Config(format!("zenoh {key} = {v}: {}", zenoh_words(e))))
}

/// `["a","b"]` for endpoints (which hold no quote or backslash: checked).
fn serde_json_list(v: &[String]) -> String {
    let quoted: Vec<String> = v
        .iter()
        .map(|s| format!("\"{}\"", s.replace(['"', '\\'], "")))
        .collect();
    format!("[{}]", quoted.join(","))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_namespace_and_endpoints_go_into_the_zenoh_config() {
        let peer = |listen: &[&str], connect: &[&str]| Links::Peer {
            listen: listen.iter().map(|s| s.to_string()).collect(),
            connect: connect.iter().map(|s| s.to_string()).collect(),
        };
        let c = zenoh_config(None, "0123456789ab", &peer(&["tcp/127.0.0.1:7447"], &[])).unwrap();
        let text = format!("{c}");
        assert!(text.contains("memas/0123456789ab"), "{text}");
        assert!(text.contains("tcp/127.0.0.1:7447"), "{text}");
        let e = zenoh_config(None, "r", &peer(&[], &["no endpoint"])).unwrap_err();
        assert!(
            e.to_string().contains("no endpoint: no PROTOCOL/HOST:PORT"),
            "{e}"
        );
        let e = zenoh_config(None, "r", &peer(&["tcp/127.0.0.1:70000"], &[])).unwrap_err();
        assert!(e.to_string().contains("port \"70000\" is no port"), "{e}");
        // zenoh's own words, without its source location
        assert_eq!(
            zenoh_words("invalid port value at /root/.cargo/registry/x/src/lib.rs:62."),
            "invalid port value"
        );
        assert_eq!(zenoh_words("at /home is fine"), "at /home is fine");
        let c = zenoh_config(None, "r", &Links::Router(vec!["tcp/127.0.0.1:7447".into()]))
            .unwrap()
            .to_string();
        assert!(
            c.contains("client") && c.contains("tcp/127.0.0.1:7447"),
            "{c}"
        );
    }

    #[test]
    fn an_endpoint_is_protocol_host_port_and_each_miss_is_named() {
        for ok in [
            "tcp/127.0.0.1:7447",
            "tcp/[::1]:7447",
            "tcp/localhost:0",
            "udp/h:1?x=1",
        ] {
            endpoint_supported(ok).unwrap_or_else(|e| panic!("{ok}: {e}"));
        }
        let said = |e: &str| endpoint_supported(e).unwrap_err();
        assert!(said("tcp/:7447").contains("no host before the port"));
        assert!(said("tcp/[::1]").contains("IPv6 address is written [ADDRESS]:PORT"));
        assert!(said("tcp/h:x").contains("port \"x\" is no port"));
        assert!(said("tcp/h:").contains("no PROTOCOL/HOST:PORT"));
        assert!(said("tcp/h").contains("no PROTOCOL/HOST:PORT"));
    }

    #[test]
    fn without_a_file_a_bridge_starts_from_the_projects_settings_not_zenohs_multicast() {
        let none = Links::Peer {
            listen: vec![],
            connect: vec![],
        };
        let c = zenoh_config(None, "r", &none).unwrap();
        let multicast = c.get_json("scouting/multicast/enabled").unwrap();
        assert_eq!(multicast, "false", "zenoh's default scouts by multicast");
        assert_eq!(c.get_json("mode").unwrap(), "\"peer\"");
    }

    #[test]
    fn the_shipped_zenoh_file_loads_and_a_misspelt_key_is_named() {
        let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../broker-config/zenoh.json5");
        let none = Links::Peer {
            listen: vec![],
            connect: vec![],
        };
        zenoh_config(Some(&shipped), "0123456789ab", &none).unwrap();
        let bad = std::env::temp_dir().join(format!("memas-zenoh-{}.json5", std::process::id()));
        std::fs::write(
            &bad,
            "{ mode: \"peer\", scoutng: { multicast: { enabled: false } } }",
        )
        .unwrap();
        let e = zenoh_config(Some(&bad), "r", &none)
            .unwrap_err()
            .to_string();
        let _ = std::fs::remove_file(&bad);
        assert!(e.contains("scoutng") && e.contains("memas-zenoh-"), "{e}");
    }
}
