//! `memas render`: the re-simulated mission is the run's own mission.

use memas_tests::{memas, memas_ok, scratch};

#[test]
fn a_rendered_mission_ends_as_it_ended_in_the_run() {
    let d = scratch("render");
    memas_ok(&[
        "experiment",
        "fig4",
        "--only",
        "memas",
        "--seeds",
        "1",
        "--missions",
        "25",
        "--in-process",
        "--out",
        d.to_str().unwrap(),
    ]);
    let run = d.join("runs").join("memas").join("seed-1");
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("world-result.json")).unwrap()).unwrap();
    for k in [0u64, 24] {
        let pic = d.join(format!("m{k}.svg"));
        let out = memas_ok(&[
            "render",
            run.to_str().unwrap(),
            "--mission",
            &k.to_string(),
            "--out",
            pic.to_str().unwrap(),
        ]);
        let said = String::from_utf8_lossy(&out.stdout).to_lowercase();
        let want: Vec<String> = r["results"][k as usize]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x["outcome"].as_str().unwrap().to_lowercase())
            .collect();
        assert!(said.contains(&want.join(", ")), "{said} vs {want:?}");
        let svg = std::fs::read_to_string(&pic).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("navigator 5"),
            "an SVG with every navigator"
        );
    }
    // --sonar adds five rays and five crosses for each navigator still active at its end
    let plain = std::fs::read_to_string(d.join("m0.svg")).unwrap();
    let rays = d.join("m0-sonar.svg");
    memas_ok(&[
        "render",
        run.to_str().unwrap(),
        "--mission",
        "0",
        "--sonar",
        "--out",
        rays.to_str().unwrap(),
    ]);
    // a picture that cannot be written names where (issue 13: it said `ImageError(…)`)
    for ext in ["svg", "png"] {
        let nowhere = d.join("no-such-folder").join(format!("m0.{ext}"));
        let out = memas_tests::memas(&[
            "render",
            run.to_str().unwrap(),
            "--mission",
            "0",
            "--out",
            nowhere.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success()
                && err.contains(nowhere.to_str().unwrap())
                && err.contains("No such file or directory")
                && !err.contains("ImageError"),
            "{err}"
        );
    }
    let rays = std::fs::read_to_string(&rays).unwrap();
    let shapes = |svg: &str| svg.matches("<polyline").count() + svg.matches("<line").count();
    let navigators = r["results"][0].as_array().unwrap().len();
    assert!(
        shapes(&rays) >= shapes(&plain) + 5 * navigators,
        "{} shapes with sonar, {} without",
        shapes(&rays),
        shapes(&plain)
    );
    let page = d.join("m24.html");
    memas_ok(&[
        "render",
        run.to_str().unwrap(),
        "--mission",
        "24",
        "--out",
        page.to_str().unwrap(),
    ]);
    let html = std::fs::read_to_string(&page).unwrap();
    let frames = html.matches("<svg").count();
    let steps = r["results"][24]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["steps"].as_u64().unwrap())
        .max()
        .unwrap();
    // the start, then one picture per step of the mission
    assert_eq!(
        frames as u64,
        steps + 1,
        "{frames} pictures for {steps} steps"
    );
    let bad = memas(&[
        "render",
        run.to_str().unwrap(),
        "--mission",
        "25",
        "--out",
        "x.svg",
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--mission 25"));
    // a run that stopped early (its summary says so) has only the missions it reached
    std::fs::write(
        run.join("summary.json"),
        r#"{"missions": 20, "complete": false}"#,
    )
    .unwrap();
    let beyond = memas(&[
        "render",
        run.to_str().unwrap(),
        "--mission",
        "22",
        "--out",
        "x.svg",
    ]);
    assert_eq!(beyond.status.code(), Some(2));
    let err = String::from_utf8_lossy(&beyond.stderr);
    assert!(
        err.contains("--mission 22: the run has missions 0 … 19 (it stopped after 20 of 25)"),
        "{err}"
    );
}
