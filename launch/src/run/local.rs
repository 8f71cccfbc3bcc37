//! A run's set-up on one machine, the same for `memas launch` and for the share of a run over
//! hosts that `memas join` runs: the folder's `config/` and `logs/`, its scenario file, the
//! iceoryx2 files of dead runs removed, the run's iceoryx2 config and that of each of its
//! domains here, the first node of each domain (so that its node-id counter is owner-only
//! before any child starts), and at the end the removal of what the run left in them. Both
//! then start their processes through [`Share`](crate::run::procs::Share).

use std::path::{Path, PathBuf};

use memas_bus::ipc::{Config, IpcTransport, Membership};

use crate::files::write_atomic;
use crate::run::iceoryx_files::{clean_dead_runs, owner_only, write_run_config};
use crate::run::procs::clean_domains;
use crate::scenario::Scenario;
use crate::Failure;

/// A run's folder and iceoryx2 domains on this machine.
pub(crate) struct LocalRun {
    run_id: String,
    /// `config/scenario.toml`, which every process of the run reads.
    pub scenario: PathBuf,
    pub logs: PathBuf,
    /// The run's iceoryx2 config file (its prefix), and the config it holds.
    pub iox_config: PathBuf,
    pub config: Config,
    /// What the run's files in these domains are named from.
    pub prefix: String,
    /// The run's domains on this machine, each with its config.
    pub domains: Vec<(usize, Config)>,
}

impl LocalRun {
    /// Set up `dir` for run `run_id` of `sc` in the domains `here`, whose files are named
    /// from `prefix`; the iceoryx2 files of dead runs are removed first, and said.
    pub fn prepare(
        dir: &Path,
        sc: &Scenario,
        run_id: &str,
        here: &[usize],
        prefix: String,
    ) -> Result<LocalRun, Failure> {
        let io = |p: &Path, e: std::io::Error| Failure::Io(format!("{}: {e}", p.display()));
        let logs = dir.join("logs");
        let config_dir = dir.join("config");
        for d in [&config_dir, &logs] {
            std::fs::create_dir_all(d).map_err(|e| io(d, e))?;
        }
        let scenario = config_dir.join("scenario.toml");
        write_atomic(&scenario, sc.to_toml().as_bytes()).map_err(|e| io(&scenario, e))?;
        let (cleaned, files) = clean_dead_runs(run_id);
        if !cleaned.is_empty() {
            eprintln!(
                "removed {files} stale iceoryx2 files of {} dead run(s): {}",
                cleaned.len(),
                cleaned.join(", ")
            );
        }
        let (config, iox_config) = write_run_config(dir, run_id)?;
        let domains = here
            .iter()
            .map(|&d| memas_bus::ipc::load_domain_config(&iox_config, run_id, d).map(|c| (d, c)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| Failure::Config(e.to_string()))?;
        Ok(LocalRun {
            run_id: run_id.to_string(),
            scenario,
            logs,
            iox_config,
            config,
            prefix,
            domains,
        })
    }

    /// The first node of every domain here, named `label`, with the node-id counters made
    /// owner-only: iceoryx2 creates a prefix's counter 0666 with its first node, so that node
    /// is this process's, made before any child starts (dropping them ends the nodes). On a
    /// failure, what the run left here is removed.
    pub fn first_nodes(&self, label: &str, agents: usize) -> Result<Vec<IpcTransport>, Failure> {
        let first = self
            .domains
            .iter()
            .map(|(_, c)| {
                IpcTransport::new(
                    c,
                    &self.run_id,
                    label,
                    agents,
                    memas_bus::LoopTiming::default(),
                    Membership::Observer,
                )
            })
            .collect::<Result<Vec<_>, _>>();
        match first {
            Ok(nodes) => {
                let tight = owner_only(&self.prefix);
                tracing::debug!(
                    "node-id counter made owner-only before the children: {tight} file(s)"
                );
                Ok(nodes)
            }
            Err(e) => {
                self.clean();
                Err(Failure::Io(e.to_string()))
            }
        }
    }

    /// Remove what the run left in its domains here (its nodes, its files); the number of
    /// files removed.
    pub fn clean(&self) -> usize {
        clean_domains(&self.domains, &self.prefix)
    }
}
