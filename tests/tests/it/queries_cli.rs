//! The query log (`navigator.prediction.queries`) and the benchmark that reads it (`memas
//! models --queries`): written by every navigator process, it changes no digest, and replaying
//! it through the live settings gives the live answers, query for query and virtual move for
//! virtual move.

use memas_tests::{memas_ok, scratch, summary, ONLINE_ALONE};

/// `memas models --queries FILE --json` with the live online settings: its rows.
fn scored(file: &std::path::Path) -> Vec<serde_json::Value> {
    let out = memas_ok(&[
        "models",
        "--queries",
        file.to_str().unwrap(),
        "--models",
        "",
        "--online",
        "0.5:0.95:aram:ddm,0.5:0.95:forest",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v["rows"].as_array().unwrap().clone()
}

#[test]
fn a_query_log_replayed_gives_the_live_answers_and_changes_no_digest() {
    let (a, b) = (scratch("queries-launch"), scratch("queries-run"));
    let common = [
        &["--missions", "150", "--seed", "5"][..],
        ONLINE_ALONE,
        // demonstrations teach the students' models: the log keeps those moves too; and a
        // drift detector watches each predator (the replay's setting forgets as well)
        &["--set", "navigator.prediction.teach_models=true"],
        &["--set", "navigator.prediction.online_forget=ddm"],
    ]
    .concat();
    let mut la = vec!["launch", "--out", a.to_str().unwrap()];
    la.extend(&common);
    la.extend(["--set", "navigator.prediction.queries=queries"]);
    memas_ok(&la);
    let mut lb = vec!["run", "--out", b.to_str().unwrap()];
    lb.extend(&common);
    memas_ok(&lb);
    let (l, r) = (summary(&a), summary(&b));
    assert_eq!(l["digest"], r["digest"], "writing the log changed the run");
    let navigators: Vec<&serde_json::Value> = l["agents"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|x| x["agent"].as_str().unwrap().starts_with("navigator-"))
        .collect();
    assert_eq!(navigators.len(), 3);
    let mut asked_total = 0;
    for (i, n) in navigators.iter().enumerate() {
        // each navigator process wrote its own log, in the run folder
        let rows = scored(&a.join("queries").join(format!("navigator-{i}.queries")));
        let (live, replayed, forest) = (&rows[0], &rows[1], &rows[2]);
        assert_eq!(live["asked"], n["moves_checked"], "navigator {i}: {live}");
        assert_eq!(live["hits"], n["moves_hit"], "navigator {i}: {live}");
        assert_eq!(replayed["asked"], live["asked"], "navigator {i}");
        assert_eq!(replayed["hits"], live["hits"], "navigator {i}: {replayed}");
        // answer for answer, queries and virtual moves alike
        assert_eq!(
            replayed["detail"]["disagreements_with_live"], 0,
            "navigator {i}: {replayed}"
        );
        assert!(
            forest["detail"]["disagreements_with_live"]
                .as_u64()
                .unwrap()
                > 0
        );
        assert_eq!(forest["asked"], live["asked"], "navigator {i}");
        // every virtual move of the filter too: the replayed model calls the same moves
        // dangerous as the live one did (the live model is the reference there)
        assert!(replayed["virtual_safe"].as_u64().unwrap() > 0, "{replayed}");
        if replayed["virtual_dangers"].as_u64().unwrap() > 0 {
            assert_eq!(replayed["danger_recall"], 1.0, "navigator {i}: {replayed}");
        }
        assert_eq!(replayed["false_alarms"], 0.0, "navigator {i}: {replayed}");
        asked_total += live["asked"].as_u64().unwrap();
    }
    assert!(asked_total > 100, "only {asked_total} queries");
    // a navigator restarted from a checkpoint would start its log there: refused up front
    let c = scratch("queries-restart");
    let out = memas_tests::memas(&[
        "launch",
        "--out",
        c.to_str().unwrap(),
        "--set",
        "on_agent_crash=restart",
        "--set",
        "navigator.prediction.queries=queries",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("navigator.prediction.queries"), "{err}");
}
