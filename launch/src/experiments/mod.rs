//! The paper's experiments: `memas experiment NAME` over many seeds (the experiments as data in
//! `launch/experiments.toml`, the planner every experiment runs through, the pre-trained
//! predator sets, each experiment's report and the opponent models' additions to it), the
//! classic minefield task, the scaling study, `memas models`, and `memas reproduce` with the
//! paper's claims and the verdicts they are judged by, under one reading or several
//! (`readings.rs`).
//!
//! May use: [`crate::run`] (every experiment is runs), [`crate::report`], the scenario,
//! [`crate::files`], [`crate::signals`].

pub mod claims;
pub mod classic;
pub mod evidence;
pub mod experiment;
pub mod models;
pub mod opponents;
pub mod plan;
pub mod predators;
pub mod queries;
pub mod readings;
pub mod report;
pub mod reproduce;
pub mod reproduce_report;
pub mod scaling;
pub mod task;
pub mod verdicts;
