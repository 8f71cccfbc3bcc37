use super::*;

#[test]
fn a_bad_scenario_file_is_named_with_its_line_column_and_key() {
    let dir = std::env::temp_dir().join(format!("memas-sc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("bad.toml");
    let err = |text: &str| {
        std::fs::write(&f, text).unwrap();
        resolve(Some(&f), &[]).unwrap_err().to_string()
    };
    let e = err("seed = 4\n[field]\nsize = \"big\"\n");
    assert!(e.contains("bad.toml:3:8: `field.size`:"), "{e}");
    assert!(e.contains("invalid type"), "{e}");
    let e = err("[field\nsize = 3\n");
    assert!(e.contains("bad.toml:1:7:"), "{e}");
    let e = err("[navigator]\nsocial = \"nope\"\n");
    assert!(e.contains(":2:10: `navigator.social`:"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A run stored before `navigator.variation` existed ran with uniform variation: it must
/// not be reused for today's MeMAS default, but still is for a run without MeMAS, where
/// variation does nothing.
#[test]
fn a_stored_run_from_before_a_default_changed_is_not_reused_where_it_matters() {
    let strip = |sc: &Scenario| {
        let toml = sc.to_toml();
        let kept: Vec<&str> = toml
            .lines()
            .filter(|l| !l.starts_with("variation ="))
            .collect();
        assert_eq!(kept.len() + 1, toml.lines().count(), "one key removed");
        kept.join("\n")
    };
    let memas = resolve(None, &[]).unwrap();
    assert_eq!(
        memas.navigator.social,
        memas_agents::scenario::Social::Memas
    );
    assert!(same_scenario(&memas.to_toml(), &memas));
    assert!(!same_scenario(&strip(&memas), &memas));
    // what `memas render` and `memas replay` re-simulate an old run folder with
    assert_eq!(
        parse_stored(&strip(&memas)).unwrap().navigator.variation,
        memas_agents::scenario::Variation::Uniform
    );
    let uniform = resolve(None, &["navigator.variation=uniform".into()]).unwrap();
    assert!(same_scenario(&strip(&memas), &uniform));

    let conv = resolve(None, &["navigator.social=none".into()]).unwrap();
    assert!(same_scenario(&strip(&conv), &conv));
    let other = resolve(None, &["navigator.social=none".into(), "seed=2".into()]).unwrap();
    assert!(!same_scenario(&strip(&conv), &other));
}

/// The same for `navigator.prediction.score` (was `cell`): it counts only where a
/// navigator predicts.
#[test]
fn more_models_than_a_report_can_list_are_refused_naming_the_key() {
    let many = vec!["\"H2\""; memas_bus::admit::MAX_MODELS].join(",");
    let on = "navigator.prediction.enabled=true".to_string();
    let e = resolve(
        None,
        &[
            on.clone(),
            format!("navigator.prediction.models=[[{many}]]"),
        ],
    )
    .unwrap_err();
    let e = format!("{e:?}");
    assert!(
        e.contains("navigator.prediction.models") && e.contains("at most"),
        "{e}"
    );
    let fewer = vec!["\"H2\""; memas_bus::admit::MAX_MODELS - 1].join(",");
    let ok = resolve(
        None,
        &[on, format!("navigator.prediction.models=[[{fewer}]]")],
    );
    assert!(ok.is_ok(), "{ok:?}");
}

#[test]
fn a_stored_run_from_before_the_score_default_changed_is_not_reused_where_it_predicts() {
    let strip = |sc: &Scenario| {
        let toml = sc.to_toml();
        assert!(toml.contains("\nscore = \"survival\""));
        toml.replace("\nscore = \"survival\"", "")
    };
    let on = "navigator.prediction.enabled=true".to_string();
    let predicting = resolve(
        None,
        &[on.clone(), r#"navigator.prediction.models=[["L1"]]"#.into()],
    )
    .unwrap();
    assert!(same_scenario(&predicting.to_toml(), &predicting));
    assert!(!same_scenario(&strip(&predicting), &predicting));
    let cell = resolve(
        None,
        &[
            on.clone(),
            r#"navigator.prediction.models=[["L1"]]"#.into(),
            "navigator.prediction.score=cell".into(),
        ],
    )
    .unwrap();
    assert!(same_scenario(&strip(&predicting), &cell));
    let blind = resolve(None, &[]).unwrap();
    assert!(same_scenario(&strip(&blind), &blind));
    // without prediction the whole section is inert (the predator sets' runs)
    let off = resolve(None, &[r#"navigator.prediction.models=[["L1"]]"#.into()]).unwrap();
    assert!(same_scenario(&blind.to_toml(), &off));
    assert!(!same_scenario(&blind.to_toml(), &predicting));
}

/// The same for the candidates' readout (was `q`) and how they model the predators (was
/// `pooled`): they count only where a navigator holds a candidate trained on D.
#[test]
fn a_stored_run_from_before_the_candidates_changed_is_not_reused_where_they_predict() {
    let strip = |sc: &Scenario| {
        let toml = sc.to_toml();
        assert!(toml.contains("\nreadout = \"aram\"") && toml.contains("\nopponents = \"apart\""));
        toml.replace("\nreadout = \"aram\"", "")
            .replace("\nopponents = \"apart\"", "")
    };
    let on = "navigator.prediction.enabled=true".to_string();
    let h2 = resolve(
        None,
        &[on.clone(), r#"navigator.prediction.models=[["H2"]]"#.into()],
    )
    .unwrap();
    assert!(same_scenario(&h2.to_toml(), &h2));
    assert!(!same_scenario(&strip(&h2), &h2));
    let spec_reading = resolve(
        None,
        &[
            on.clone(),
            r#"navigator.prediction.models=[["H2"]]"#.into(),
            "navigator.prediction.readout=q".into(),
            "navigator.prediction.opponents=pooled".into(),
        ],
    )
    .unwrap();
    assert!(same_scenario(&strip(&h2), &spec_reading));
    // Fig. 5's actual model and runs without prediction are untouched by the change
    for set in [
        vec![
            on.clone(),
            r#"navigator.prediction.models=[["actual"]]"#.into(),
        ],
        vec!["seed=1".into()],
    ] {
        let sc = resolve(None, &set).unwrap();
        assert!(same_scenario(&strip(&sc), &sc), "{set:?}");
    }
}

#[test]
fn a_set_value_the_schema_refuses_names_its_key() {
    for (set, key) in [
        ("navigator.social=foo", "`navigator.social`"),
        ("field.size=x", "`field.size`"),
        ("on_agent_crash=rstart", "`on_agent_crash`"),
    ] {
        let e = resolve(None, &["navigators=4".to_string(), set.to_string()])
            .err()
            .unwrap()
            .to_string();
        assert!(e.starts_with(&format!("--set {set}: {key}: ")), "{e}");
    }
    assert!(resolve(None, &["on_agent_crash=restart".to_string()]).is_ok());
}

#[test]
fn external_commands_split_like_a_shell_and_bad_ones_name_the_key() {
    let set = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let sc = resolve(
        None,
        &set(&[r#"external.navigators=["", "python3 'my agent.py' --fast"]"#]),
    )
    .expect("resolves");
    let c = sc.external.commands(sc.navigators, sc.predators);
    assert_eq!(c.len(), 6);
    assert_eq!(c[0], None, "an empty entry keeps ours");
    assert_eq!(
        c[1].as_deref(),
        Some(&["python3".to_string(), "my agent.py".into(), "--fast".into()][..])
    );
    assert!(sc.snapshot_in_obs, "an external agent is sent the field");
    // the resolved file keeps the commands; a scenario without any has no [external]
    assert!(sc.to_toml().contains("[external]"));
    assert!(!resolve(None, &[]).unwrap().to_toml().contains("external"));
    let err = |o: &str| resolve(None, &set(&[o])).unwrap_err().to_string();
    assert!(err(r#"external.predators=["a", "b", "c", "d"]"#)
        .starts_with("external.predators: 4 commands for 3 slots"),);
    assert!(err(r#"external.navigators=["python3 'x"]"#)
        .starts_with("external.navigators[0]: \"python3 'x\" does not split"));
    assert!(err("external.navigatrs=[]").contains("unknown key `external.navigatrs`"));
    assert!(
        err("feild.size=9").ends_with("unknown key `feild.size`; did you mean `field.size`?"),
        "{}",
        err("feild.size=9")
    );
    assert!(!err("zzzzzz=1").contains("did you mean"));
}

#[test]
fn the_default_scenario_parses_and_overrides_apply() {
    let s = resolve(None, &[]).unwrap();
    assert_eq!((s.navigators, s.predators, s.field.size), (3, 3, 12));
    let s = resolve(
        None,
        &[
            "navigators=5".into(),
            "field.size=20".into(),
            "navigator.social=none".into(),
        ],
    )
    .unwrap();
    assert_eq!((s.navigators, s.field.size), (5, 20));
    assert_eq!(s.world().navigators, 5);
    assert_eq!(s.agents_view().world.field.size, 20);
}

#[test]
fn predator_files_a_scenario_needs_are_named() {
    let e = |set: &[&str]| {
        let sc = resolve(None, &set.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap();
        check_files(&sc).unwrap_err().to_string()
    };
    assert!(e(&["predator.policy=frozen"]).starts_with("predator.checkpoints"));
    let m = e(&[
        "navigator.prediction.enabled=true",
        "navigator.prediction.models=[[\"M1\"]]",
    ]);
    assert!(m.starts_with("navigator.prediction.data"), "{m}");
    let m = e(&[
        "predator.policy=frozen",
        "predator.checkpoints=/nonexistent/memas",
    ]);
    assert!(m.contains("/nonexistent/memas/predator-0.ckpt"), "{m}");
    // the default scenario needs no file
    check_files(&resolve(None, &[]).unwrap()).unwrap();
}

#[test]
fn unknown_keys_are_named() {
    let e = resolve(None, &["field.sise=3".into()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("field.sise"), "{e}");
    let dir = std::env::temp_dir().join(format!("memas-sc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("bad.toml");
    std::fs::write(&p, "missions = 3\n[field]\nmiens = 4\n").unwrap();
    let e = resolve(Some(&p), &[]).unwrap_err().to_string();
    assert!(e.contains("miens"), "{e}");
    let e = resolve(None, &["navigators=500".into()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("navigators"), "{e}");
}

/// Waits and cadences never change a result, so a finished run is reused under others;
/// the step times are part of what a run reports, so a run without them is not.
#[test]
fn a_stored_run_is_reused_under_other_waits_but_not_without_its_step_times() {
    let stored = resolve(None, &[]).unwrap().to_toml();
    for set in [
        "runtime.deadline_s=30.0",
        "runtime.startup_s=5.0",
        "runtime.checkpoint_every=0",
        "runtime.status_ms=20",
    ] {
        assert!(
            same_scenario(&stored, &resolve(None, &[set.into()]).unwrap()),
            "{set}"
        );
    }
    let timed = resolve(None, &["runtime.measure_steps=true".into()]).unwrap();
    assert!(!same_scenario(&stored, &timed));
}

#[test]
fn runtime_values_out_of_range_are_named() {
    for (set, key) in [
        ("runtime.status_ms=0", "runtime.status_ms"),
        ("runtime.status_ms=100000", "runtime.status_ms"),
        ("runtime.deadline_s=-1.0", "runtime.deadline_s"),
    ] {
        let e = resolve(None, &[set.to_string()]).unwrap_err().to_string();
        assert!(e.starts_with(key), "{set}: {e}");
    }
    let sc = resolve(None, &["runtime.status_ms=20".to_string()]).unwrap();
    assert_eq!(
        sc.agents_view().world.runtime.loop_timing().status_every,
        std::time::Duration::from_millis(20)
    );
}

/// The settings that only some predator policies have are refused by the scenario's own
/// check (`PredatorSpec::validate`), before any file is looked at.
#[test]
fn predator_settings_their_policy_lacks_are_named() {
    let e = |set: &[&str]| {
        resolve(None, &set.iter().map(|s| s.to_string()).collect::<Vec<_>>())
            .unwrap_err()
            .to_string()
    };
    assert!(e(&["predator.policy=learn"]).starts_with("predator.checkpoints"));
    assert!(e(&["predator.record=x"]).starts_with("predator.record"));
    assert!(e(&["predator.switch_at=5"]).starts_with("predator.switch_at"));
    assert!(e(&["predator.keep_learning=true"]).starts_with("predator.keep_learning"));
    let m = e(&["navigator.variation_prob=1.5"]);
    assert!(m.starts_with("navigator.variation_prob"), "{m}");
}

/// Every key declared with a changed default is a key of the schema (a misspelt one would be
/// silently skipped when a stored run is read back), its old value is one the schema accepts,
/// and today's default differs from it.
#[test]
fn every_changed_default_names_a_key_and_a_value_of_the_schema() {
    let known: toml::Table = Scenario::default().to_toml().parse().unwrap();
    let mut n = 0;
    for c in changed_defaults() {
        let mut v = &toml::Value::Table(known.clone());
        for part in c.key.split('.') {
            v = v
                .get(part)
                .unwrap_or_else(|| panic!("{}: not a key of the scenario", c.key));
        }
        assert_ne!(
            v.as_str(),
            Some(c.was),
            "{}: the default did not change",
            c.key
        );
        resolve(None, &[format!("{}=\"{}\"", c.key, c.was)])
            .unwrap_or_else(|e| panic!("{}: {e}", c.key));
        n += 1;
    }
    assert_eq!(n, 5, "the changed defaults declared in the sections");
}

/// The shipped default scenario file states the defaults the code declares: a value it
/// shows is the value a key left out takes.
#[test]
fn the_shipped_default_file_states_the_declared_defaults() {
    assert_eq!(resolve(None, &[]).unwrap(), Scenario::default());
}

#[test]
fn a_run_folder_given_as_the_scenario_says_what_can_be_done_with_its_run() {
    let dir = std::env::temp_dir().join(format!("memas-sc-folder-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("config")).unwrap();
    let said = |d: &std::path::Path| resolve(Some(d), &[]).unwrap_err().to_string();
    assert!(!said(&dir).contains("it holds"), "{}", said(&dir));
    std::fs::write(dir.join("config/scenario.toml"), "").unwrap();
    assert!(
        said(&dir).contains("it holds a run: `--resume"),
        "{}",
        said(&dir)
    );
    std::fs::write(dir.join("summary.json"), r#"{"complete": true}"#).unwrap();
    let s = said(&dir);
    assert!(
        s.contains("finished run") && s.contains("--missions M") && s.contains("memas evaluate"),
        "{s}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
