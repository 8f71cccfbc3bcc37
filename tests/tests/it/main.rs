//! The whole-system tests: one test binary, a module per subject (the one-integration-test-
//! binary layout: one link of iceoryx2 and zenoh for all of them, not one per file).
//!
//! Run one subject with a filter on its module: `cargo test -p memas-tests --test it live::`.
//! The ignored ones are run by `.ci/run` by name: `-- --ignored hostile::` (a stress run and a
//! flood, in release, alone on the machine), `-- --ignored joined:: full_disk::` (they need
//! root), and the TLS build's `multihost::tls`.
//!
//! Each module's tests run beside the others' (two at a time on two cores, as cargo ran the
//! test binaries one after another, each two tests at a time); a test that must not meet a live
//! run of another (hostile's) takes its module's turn lock. The one test whose verdict any
//! other launch would change — a launcher killed with SIGKILL, whose files the *next* launch
//! must remove and name — is a binary of its own, `tests/tests/orphans.rs`.
//!
//! Each test's processes are started from the binaries [`memas_tests::bin`] builds once per
//! test process, visibly (cargo's progress on the standard error).

mod classic_cli;
mod digests;
mod experiment_cli;
mod first_hour;
mod full_disk;
mod hostile;
mod joined;
mod live;
mod multihost;
mod predators_cli;
mod queries_cli;
mod reliability;
mod render_cli;
mod replay_cli;
mod reproduce_cli;
mod restart;
mod run_folder;
