//! A run, from its folder to its processes: `memas launch` and `memas run` (the command, the
//! run folder and its lock), the processes of a launch over iceoryx2 (spawned, handed the run
//! key, supervised, restarted from checkpoints), the run's iceoryx2 files, a run in one process
//! over the in-memory transport, runs over several hosts (the hosts file, `memas join`), and
//! `memas evaluate` (a run's navigators, frozen, on fresh missions).
//!
//! May use: the scenario, [`crate::report`] (what a run writes), [`crate::files`],
//! [`crate::signals`]. Nothing here uses the experiments, the inspectors or the benches: they
//! are built on runs.

pub mod command;
pub mod end;
pub mod evaluate;
pub mod folder;
pub mod hosts;
pub mod iceoryx_files;
pub mod in_process;
pub mod join;
pub(crate) mod local;
pub(crate) mod procs;
pub mod spawn;
mod supervise;
