//! `memas classic` end to end, as CONTRACT.md specifies it: files, fields, determinism across
//! job counts, and clear errors that name the flag.

use memas_tests::{memas, memas_ok, scratch, summary};

#[test]
fn classic_writes_every_promised_file_and_field() {
    let d = scratch("classic-files");
    memas_ok(&[
        "classic",
        "--seeds",
        "3",
        "--trials",
        "300",
        "--jobs",
        "2",
        "--out",
        d.to_str().unwrap(),
    ]);
    for f in [
        "summary.json",
        "blocks.csv",
        "report.md",
        "success.svg",
        "success.png",
    ] {
        assert!(d.join(f).exists(), "{f} missing");
    }
    let s = summary(&d);
    assert_eq!(s["seeds"].as_array().unwrap().len(), 3);
    assert_eq!(s["trials"], 300);
    let blocks = s["success_rate_by_block"].as_array().unwrap();
    assert_eq!(blocks.len(), 3);
    let last = blocks[2].as_f64().unwrap();
    assert_eq!(s["final_success_rate"].as_f64().unwrap(), last);
    assert!(s["ci95"].as_f64().unwrap() >= 0.0);
    assert!(s["f2_nodes"].as_f64().unwrap() > 10.0);
    assert!(s["steps"].as_u64().unwrap() > 300 * 3);
    assert_eq!(s["digest"].as_str().unwrap().len(), 64);
    assert!(s["wall_s"].as_f64().unwrap() > 0.0);
    assert_eq!(s["config"]["field"], 16);
    // learning happens: the last block beats the first on average
    assert!(last > blocks[0].as_f64().unwrap(), "{blocks:?}");
    let csv = std::fs::read_to_string(d.join("blocks.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3 * 3);
    let png = std::fs::read(d.join("success.png")).unwrap();
    assert_eq!(&png[..4], b"\x89PNG");
}

#[test]
fn the_digest_does_not_depend_on_the_number_of_jobs() {
    let a = scratch("classic-jobs1");
    let b = scratch("classic-jobs2");
    for (d, j) in [(&a, "1"), (&b, "2")] {
        memas_ok(&[
            "classic",
            "--seeds",
            "2",
            "--trials",
            "150",
            "--field",
            "10",
            "--mines",
            "5",
            "--agents",
            "2",
            "--jobs",
            j,
            "--out",
            d.to_str().unwrap(),
        ]);
    }
    let (sa, sb) = (summary(&a), summary(&b));
    assert_eq!(sa["digest"], sb["digest"]);
    assert_eq!(sa["success_rate_by_block"], sb["success_rate_by_block"]);
    // a different first seed gives a different digest
    let c = scratch("classic-seed");
    let out = memas(&[
        "classic",
        "--seeds",
        "2",
        "--seed",
        "9",
        "--trials",
        "150",
        "--field",
        "10",
        "--mines",
        "5",
        "--agents",
        "2",
        "--out",
        c.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    assert_ne!(summary(&c)["digest"], sa["digest"]);
}

#[test]
fn both_learners_are_keyed_by_name() {
    let d = scratch("classic-both");
    memas_ok(&[
        "classic",
        "--seeds",
        "2",
        "--trials",
        "200",
        "--learner",
        "falcon,mlp",
        "--out",
        d.to_str().unwrap(),
    ]);
    let s = summary(&d);
    assert!(s["final_success_rate"]["falcon"].is_number());
    assert!(s["final_success_rate"]["mlp"].is_number());
    assert_eq!(s["config"]["learners"][1]["td"]["discount"], 0.9);
}

#[test]
fn bad_arguments_fail_with_exit_2_and_name_the_flag() {
    let d = scratch("classic-bad");
    for (args, flag) in [
        (vec!["--learner", "svm"], "--learner"),
        (vec!["--mines", "10000"], "--mines"),
        (vec!["--discount", "1.5"], "--discount"),
        (vec!["--agents", "0"], "--agents"),
    ] {
        let mut a = vec!["classic", "--out", d.to_str().unwrap()];
        a.extend(args);
        let out = memas(&a);
        assert_eq!(out.status.code(), Some(2), "{a:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        let line = err.lines().last().unwrap_or("");
        assert!(
            line.starts_with("error: ") && line.contains(flag),
            "{a:?}: {err}"
        );
    }
}

#[test]
fn bench_falcon_reports_json_with_the_machine() {
    let out = memas_ok(&["bench", "falcon", "--json", "--time-scale", "0.02"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["machine"]["cores"].as_u64().unwrap() >= 1);
    let pts = v["points"].as_array().unwrap();
    assert_eq!(
        pts.iter()
            .map(|p| p["nodes"].as_u64().unwrap())
            .collect::<Vec<_>>(),
        vec![100, 1000, 5000]
    );
    assert!(pts
        .iter()
        .all(|p| p["decisions_per_s"].as_f64().unwrap() > 0.0));
    assert!(v["trial"]["steps_per_s"].as_f64().unwrap() > 0.0);
    // a decision at the node counts the run reached in its last third: more nodes than at
    // the start of that third, a cost that is a positive number
    let late = &v["trial"]["late"];
    let codes = late["codes"].as_array().unwrap();
    assert!(
        codes[1].as_f64().unwrap() >= codes[0].as_f64().unwrap(),
        "{late}"
    );
    assert!(late["us_per_decision"].as_f64().unwrap() > 0.0, "{late}");
}

#[test]
fn bench_world_sets_the_rules_beside_the_system_step() {
    let out = memas_ok(&["bench", "world", "--json", "--time-scale", "0.05"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let pts = v["points"].as_array().unwrap();
    assert_eq!(
        pts.iter()
            .map(|p| p["agents"].as_u64().unwrap())
            .collect::<Vec<_>>(),
        vec![1, 6, 48]
    );
    for p in pts {
        let (rules, system) = (
            p["rules_steps_per_s"].as_f64().unwrap(),
            p["system_steps_per_s"].as_f64().unwrap(),
        );
        assert!(rules > 0.0 && system > 0.0, "{p}");
        // the rules alone are a part of the system's step, which also learns
        assert!(rules > system, "{p}");
        assert!(p["system_steps"].as_u64().unwrap() > 0, "{p}");
    }
}

#[test]
fn bench_ipc_measures_the_transport_against_a_bare_iceoryx2_round_trip() {
    let out = memas_ok(&["bench", "ipc", "--json", "--time-scale", "0.02"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let bare = v["bare_iceoryx2_us"]["p50"].as_f64().unwrap();
    assert!(
        bare > 0.0 && v["bare_iceoryx2_us"]["rounds"].as_f64().unwrap() >= 40.0,
        "{v}"
    );
    // every floor free and on one core: bare iceoryx2, and under it the Unix datagram and the
    // pipe (a host that will not keep a thread on a core gives no one-core figure: null)
    for k in [
        "bare_iceoryx2_one_core_us",
        "os_floor_us",
        "os_floor_one_core_us",
        "pipe_floor_us",
        "pipe_floor_one_core_us",
    ] {
        let o = &v[k];
        if k.ends_with("one_core_us") && o["p50"].is_null() {
            continue;
        }
        assert!(
            o["p50"].as_f64().unwrap() > 0.0 && o["rounds"].as_f64().unwrap() >= 40.0,
            "{k}: {v}"
        );
    }
    assert!(v["bare_p50_vs_os_floor"].as_f64().unwrap() > 0.0, "{v}");
    assert!(
        v["os_floor_p50_vs_pipe_floor"].as_f64().unwrap() > 0.0,
        "{v}"
    );
    let pts = v["points"].as_array().unwrap();
    assert_eq!(pts.len(), 4);
    for p in pts {
        assert!(p["raw_p50_vs_bare_iceoryx2"].as_f64().unwrap() > 0.0, "{p}");
        assert_eq!(p["same_digest"], true, "{p}");
    }
    // and a run over two domains bridged by zenoh against the same run on one host
    let h = &v["hosts"];
    assert_eq!(h["same_digest"], true, "{h}");
    assert!(h["step_p50_two_vs_one"].as_f64().unwrap() > 0.0, "{h}");
}
