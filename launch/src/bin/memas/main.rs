//! `memas`: the command-line entry point (CONTRACT.md). The flags are in `cli.rs`, what each
//! command does with them in `commands.rs`.
#![forbid(unsafe_code)]

mod cli;
mod commands;

use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use memas_launch::{bench, Failure};

use cli::{Cli, Cmd};
use commands::*;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Launch(a) => run_live(a, true),
        Cmd::Run(a) => run_live(a, false),
        Cmd::Experiment(a) => run_experiment(a),
        Cmd::Reproduce(a) => run_reproduce(a),
        Cmd::TrainPredators(a) => run_train(a),
        Cmd::Models(a) => run_models(a),
        Cmd::Render(a) => {
            memas_launch::inspect::render::render(&a.run_dir, a.mission, &a.out, a.sonar).map(|o| {
                println!("mission {}: {o}; wrote {}", a.mission, a.out.display());
            })
        }
        Cmd::Replay(a) => run_replay(&a.run_dir),
        Cmd::Top(a) => {
            if !(a.every.is_finite() && a.every > 0.0) {
                Err(Failure::Config(format!(
                    "--every {}: a positive number of seconds",
                    a.every
                )))
            } else {
                memas_launch::inspect::top::top(
                    &a.run_dir,
                    Duration::from_secs_f64(a.every),
                    a.frames,
                )
            }
        }
        Cmd::Ps(a) => memas_launch::inspect::ps::rows(&a.run_dir).map(|rows| {
            if a.json {
                println!("{}", serde_json::Value::Array(rows));
            } else {
                memas_launch::inspect::ps::print(&a.run_dir, &rows);
            }
        }),
        Cmd::Runs(a) => memas_launch::inspect::runs::runs(&a.dir),
        Cmd::Logs(a) => {
            memas_launch::inspect::runs::logs(&a.run_dir, a.process.as_deref(), a.follow)
        }
        Cmd::Echo(a) => match &a.service {
            Some(s) => memas_launch::inspect::tap::echo(&a.run_dir, s, a.count, a.seconds),
            None => memas_launch::inspect::tap::services(&a.run_dir),
        },
        Cmd::Hz(a) => match &a.service {
            Some(s) => memas_launch::inspect::tap::hz(&a.run_dir, s, a.seconds),
            None => memas_launch::inspect::tap::services(&a.run_dir),
        },
        Cmd::Evaluate(a) => {
            memas_launch::run::evaluate::evaluate(memas_launch::run::evaluate::EvaluateOptions {
                run_dir: a.run_dir,
                missions: a.missions,
                out: a.out,
                force: a.force,
                launch: a.launch,
            })
        }
        Cmd::Graph(a) => memas_launch::inspect::graph::graph(&a.run_dir, a.seconds).and_then(|g| {
            print!("{}", memas_launch::inspect::graph::text(&g));
            match &a.out {
                Some(out) => memas_launch::inspect::graph::picture(&g, out)
                    .map(|()| println!("picture in {}", out.display())),
                None => Ok(()),
            }
        }),
        Cmd::Stop(a) => memas_launch::inspect::runs::stop(&a.run_dir, Duration::from_secs(a.wait)),
        Cmd::Classic(a) => run_classic(a),
        Cmd::Bench(b) => bench::run(&b.what, b.json, b.time_scale),
        Cmd::BenchEcho(a) => run_echo(a),
        Cmd::Join(a) => memas_launch::run::join::join(a.dir.as_deref()),
        Cmd::Router(a) => memas_launch::run::hosts::router(a.zenoh_config.as_deref(), &a.listen),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// The command-line reference (docs/cli.md): every subcommand's full help, as `memas help
/// SUB` prints it, generated from the flag definitions above so that it cannot drift.
#[cfg(test)]
fn cli_reference() -> String {
    use clap::CommandFactory;
    let mut cli = Cli::command().term_width(100);
    let mut out = String::from(
        "# The `memas` command line\n\n\
         Generated from the flag definitions (`launch/src/bin/memas/cli.rs`) by the test \
         `the_cli_reference_is_the_one_the_flags_give`; `MEMAS_BLESS=1 cargo test -p \
         memas-launch --bin memas` writes it again after a change.\n\n",
    );
    out.push_str("```text\n");
    out.push_str(&cli.render_long_help().to_string());
    out.push_str("```\n");
    let subs: Vec<clap::Command> = cli
        .get_subcommands()
        .filter(|s| !s.is_hide_set())
        .cloned()
        .collect();
    for s in subs {
        let name = s.get_name().to_string();
        out.push_str(&format!("\n## memas {name}\n\n```text\n"));
        let help = s
            .bin_name(format!("memas {name}"))
            .render_long_help()
            .to_string();
        out.push_str(help.trim_end());
        out.push_str("\n```\n");
    }
    out
}

#[cfg(test)]
mod tests {
    /// What a user reads — the help of every command and the shipped scenario's comments —
    /// cites no file a clone lacks (the spec is not part of it; docs/readings.md carries its
    /// readings).
    #[test]
    fn the_help_and_the_shipped_scenario_cite_only_what_a_clone_has() {
        for (what, text) in [
            ("the help", super::cli_reference()),
            (
                "launch/scenarios/default.toml",
                memas_launch::scenario::DEFAULT_SCENARIO.to_string(),
            ),
        ] {
            for cited in ["spec/", "spec §", "algorithms.md"] {
                assert!(!text.contains(cited), "{what} cites `{cited}`");
            }
        }
    }

    #[test]
    fn the_cli_reference_is_the_one_the_flags_give() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/cli.md");
        let want = super::cli_reference();
        if std::env::var_os("MEMAS_BLESS").is_some() {
            std::fs::write(&path, &want).unwrap();
        }
        let have = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            have == want,
            "docs/cli.md is not the reference the flags give: run `MEMAS_BLESS=1 cargo test -p \
             memas-launch --bin memas` and commit it"
        );
    }
}
