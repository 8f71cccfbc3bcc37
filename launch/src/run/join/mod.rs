//! A host's share of a run started on that host (issue 15): `memas join`, run there by the
//! host's `start` command in the hosts file (`["ssh", "b.example", "memas", "join"]`), takes a
//! ticket from the launcher on its standard input — the run id and key, the scenario, the hosts
//! file and the files the scenario reads — starts the host's bridge and processes in the
//! host's own iceoryx2 domain, and reports on its standard output what it started and how each
//! ended. The launcher supervises them through those reports as it does its own children;
//! the end of the launcher's side of the pipe (its exit, a lost ssh connection) stops the
//! share, as SIGINT and SIGTERM do, and the join leaves no process and no shared memory.
//!
//! The protocol, a line each, after the ticket:
//! - launcher → join: the ticket (one JSON line), then the bytes of each shipped file in turn;
//!   then nothing until the end of the stream, which means stop;
//! - join → launcher: `spawned LABEL ROLE ID PID`, … `ready`, then `exited LABEL STATUS WORDS`
//!   (STATUS: the raw wait status; WORDS: the last line of its log) as processes end, or
//!   `error CODE MESSAGE` if the share could not start (CODE: its exit code, 2 for a config
//!   error); a line of no report is ignored (and quoted if the start fails); and, once
//!   stopped, `checkpoints LABEL M …`, the missions of each process's checkpoints, from which
//!   a restart goes on.
//!
//! `launcher.rs` is the launcher's side, `share.rs` the joined host's (`memas join`); this
//! file, what both read: the ticket and what a joined host cannot do yet.

mod launcher;
mod share;

pub(crate) use launcher::start;
pub use share::join;

use serde::{Deserialize, Serialize};

use crate::run::hosts::Hosts;
use crate::scenario::Scenario;
use crate::Failure;

/// The version of the ticket: a join of another build refuses a ticket it cannot read.
pub(crate) const TICKET_VERSION: u32 = 1;
/// The most a ticket line may hold (the scenario and the hosts file).
pub(crate) const TICKET_MAX: u64 = 1 << 20;

/// What the launcher hands a host's join. Its `Debug` leaves the run key out.
#[derive(Serialize, Deserialize)]
pub(crate) struct Ticket {
    pub(crate) version: u32,
    pub(crate) run_id: String,
    pub(crate) key: String,
    /// The host's domain.
    pub(crate) domain: usize,
    /// The run's resolved scenario (its file paths rewritten by the join to the shipped files).
    pub(crate) scenario: String,
    pub(crate) hosts: Hosts,
    /// Going on from the checkpoints of this mission, in the share's own folder (a restart).
    pub(crate) resume: Option<u64>,
    /// The text of the hosts file's zenoh configuration.
    pub(crate) zenoh_config: Option<String>,
    pub(crate) files: Vec<Shipped>,
}

impl std::fmt::Debug for Ticket {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ticket")
            .field("version", &self.version)
            .field("run_id", &self.run_id)
            .field("key", &"…")
            .field("domain", &self.domain)
            .field("hosts", &self.hosts)
            .field("resume", &self.resume)
            .field("files", &self.files)
            .finish_non_exhaustive()
    }
}

/// A file the scenario reads, sent after the ticket line.
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct Shipped {
    /// The scenario key that names it (or its folder).
    pub(crate) key: String,
    /// Its file name.
    pub(crate) name: String,
    pub(crate) len: u64,
}

/// The scenario keys whose files a ticket may carry.
pub(crate) const SHIPPED_KEYS: [&str; 3] = [
    "predator.checkpoints",
    "predator.switch_to",
    "navigator.prediction.data",
];

/// The keys of the files a scenario reads, and for each whether it names a folder of the
/// predators' networks: with its path in `sc`.
pub(crate) fn file_keys(sc: &Scenario) -> Vec<(&'static str, bool, String)> {
    use memas_agents::scenario::PredatorPolicy;
    let mut v = Vec::new();
    let frozen = sc.predator.policy == PredatorPolicy::Frozen;
    if !sc.predator.checkpoints.is_empty()
        && (frozen || sc.navigator.prediction.needs(0..sc.navigators).checkpoints)
    {
        v.push((SHIPPED_KEYS[0], true, sc.predator.checkpoints.clone()));
    }
    if sc.predator.switch_at > 0 {
        v.push((SHIPPED_KEYS[1], true, sc.predator.switch_to.clone()));
    }
    if sc.navigator.prediction.needs(0..sc.navigators).data {
        v.push((SHIPPED_KEYS[2], false, sc.navigator.prediction.data.clone()));
    }
    v
}

/// Refuse what a run with joined hosts cannot do yet, naming it; before anything starts.
pub fn check(hosts: &Hosts, sc: &Scenario, record: bool) -> Result<(), Failure> {
    let Some(d) = (0..hosts.hosts.len()).find(|&d| hosts.joined(d)) else {
        return Ok(());
    };
    let name = &hosts.hosts[d].name;
    let no = |what: &str| {
        Err(Failure::Config(format!(
            "{}: host {name:?} is started by its own command: {what} not yet with such a host",
            hosts.file.display()
        )))
    };
    use memas_agents::scenario::PredatorPolicy;
    if record {
        return no("--record (each host would keep its message logs)");
    }
    if sc.predator.policy == PredatorPolicy::Learn || !sc.predator.record.is_empty() {
        return no("predators that write files (predator.policy = \"learn\", predator.record)");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::share::read_ticket;
    use super::*;
    use std::path::PathBuf;

    fn ticket_with(hosts: Hosts, files: Vec<Shipped>) -> String {
        let t = Ticket {
            version: TICKET_VERSION,
            run_id: "0123456789ab".into(),
            key: "00".repeat(32),
            domain: 1,
            scenario: String::new(),
            hosts,
            resume: None,
            zenoh_config: None,
            files,
        };
        serde_json::to_string(&t).unwrap() + "\n"
    }

    fn two_hosts() -> Hosts {
        let h = |name: &str| crate::run::hosts::Host {
            name: name.into(),
            listen: vec![],
            connect: vec![],
            start: vec![],
        };
        Hosts {
            file: PathBuf::from("h.toml"),
            hosts: vec![h("a"), h("b")],
            placement: vec![0, 0, 1],
            zenoh_config: None,
            router: vec![],
        }
    }

    #[test]
    fn a_tickets_debug_leaves_the_key_out() {
        let text = ticket_with(two_hosts(), vec![]);
        let t: Ticket = serde_json::from_str(text.trim()).unwrap();
        let shown = format!("{t:?}");
        assert!(!shown.contains(&"00".repeat(32)), "{shown}");
        assert!(
            shown.contains("0123456789ab") && shown.contains("key: \"…\""),
            "{shown}"
        );
    }

    #[test]
    fn a_ticket_names_no_file_outside_its_folder_and_carries_all_it_says() {
        let read = |text: String| read_ticket(&mut std::io::Cursor::new(text.into_bytes()));
        let file = |name: &str| Shipped {
            key: "predator.checkpoints".into(),
            name: name.into(),
            len: 3,
        };
        for bad in ["../x", "a/b", "..", ""] {
            let e = read(ticket_with(two_hosts(), vec![file(bad)])).unwrap_err();
            assert!(e.to_string().contains("a file"), "{bad:?}: {e}");
        }
        let e = read(ticket_with(two_hosts(), vec![file("predator-0.ckpt")]) + "ab")
            .unwrap_err()
            .to_string();
        assert!(e.contains("ends after 2 of 3 bytes"), "{e}");
        let (t, files) =
            read(ticket_with(two_hosts(), vec![file("predator-0.ckpt")]) + "abc").unwrap();
        assert_eq!((t.domain, files), (1, vec![b"abc".to_vec()]));
        let e = read("no ticket".into()).unwrap_err().to_string();
        assert!(e.contains("no whole line"), "{e}");
    }

    #[test]
    fn a_tickets_hosts_are_checked_as_a_hosts_file_is() {
        let mut h = two_hosts();
        assert!(h.validate(1, 1).is_ok());
        h.hosts[1].name = "../b".into();
        assert!(h.validate(1, 1).unwrap_err().contains("letters, digits"));
        let mut h = two_hosts();
        h.placement = vec![0, 1];
        assert!(h.validate(1, 1).unwrap_err().contains("places 2 processes"));
        let mut h = two_hosts();
        h.hosts[1].start = vec!["ssh".into()];
        h.hosts[1].listen = vec!["tcp/10.0.0.2:0".into()];
        assert!(h.validate(1, 1).unwrap_err().contains("port 0"));
    }
}
