//! Stored results stay reproducible (issue 17): fresh runs of a few fixed seeds give the
//! digests that the build before the FALCON speed work gave (built from aa0574b's learning
//! code, which the commits up to the FALCON memo did not touch; the speed work must leave
//! every digest unchanged: a change that moves one is a different experiment).
//! When a digest moves on purpose (a changed default, through `CHANGED_DEFAULTS`), say so in
//! the commit and in docs/readings.md, and update it here.

use memas_tests::{memas_ok, scratch, summary};

fn digest_of(args: &[&str], name: &str) -> String {
    let d = scratch(name);
    let mut a = args.to_vec();
    a.extend(["--out", d.to_str().unwrap()]);
    memas_ok(&a);
    summary(&d)["digest"].as_str().unwrap_or("").to_string()
}

#[test]
fn the_classic_task_gives_its_stored_digest() {
    assert_eq!(
        digest_of(
            &["classic", "--seeds", "2", "--trials", "1000"],
            "dg-classic"
        ),
        "613e9908041cbc222dd2e08e7ce31252d897ce45c2fb1ab5d6685ee0fd71fcef"
    );
}

#[test]
fn the_default_scenario_gives_its_stored_digest() {
    assert_eq!(
        digest_of(&["run", "--missions", "300", "--seed", "4"], "dg-run"),
        "eab7967ee1a2a7239c4eae1267a9ddc9793934c47a50cf3f04745eb827f80fb2"
    );
}

#[test]
fn in_process_runs_give_the_same_digest_in_turns_and_on_a_thread_per_node() {
    // the in-process drivers (runtime.in_process_threads): one thread in turns, the default,
    // and a thread per node, as every in-process result before it was made
    for (social, want) in [
        (
            "memas",
            "eab7967ee1a2a7239c4eae1267a9ddc9793934c47a50cf3f04745eb827f80fb2",
        ),
        ("none", ""),
        ("ae", ""),
        ("ptl", ""),
    ] {
        let args = |threads: bool| {
            [
                "run".to_string(),
                "--missions".into(),
                "300".into(),
                "--seed".into(),
                "4".into(),
                "--set".into(),
                format!("navigator.social=\"{social}\""),
                "--set".into(),
                format!("runtime.in_process_threads={threads}"),
            ]
        };
        let digest = |threads: bool| {
            let a = args(threads);
            let a: Vec<&str> = a.iter().map(|s| s.as_str()).collect();
            digest_of(&a, &format!("dg-driver-{social}-{threads}"))
        };
        let turns = digest(false);
        assert_eq!(turns, digest(true), "{social}");
        if !want.is_empty() {
            assert_eq!(turns, want, "{social}");
        }
    }
}

#[test]
fn demonstration_and_tuple_learning_give_their_stored_digest() {
    assert_eq!(
        digest_of(
            &[
                "experiment",
                "fig4",
                "--only",
                "memas,ptl",
                "--seeds",
                "1",
                "--missions",
                "300",
                "--in-process",
            ],
            "dg-fig4"
        ),
        "e7c860a546ba5b271f531ed64e8040f1f44191c632047706470362fc5f11268f"
    );
}

#[test]
fn trained_predators_and_behaviour_prediction_give_their_stored_digest() {
    assert_eq!(
        digest_of(
            &[
                "experiment",
                "fig5",
                "--seeds",
                "1",
                "--missions",
                "200",
                "--train-missions",
                "100",
                "--record-missions",
                "20",
                "--in-process",
            ],
            "dg-fig5"
        ),
        "29254e1652cb575fbdcba0010d0dc77beded2a776cf0dea6e81b2f5d63b84a1d"
    );
}
