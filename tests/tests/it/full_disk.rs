//! A full disk (issue 13): every process that cannot write says which file, none panics, the
//! run stops cleanly and leaves no half-written file. The disk is a 3 MiB tmpfs, which needs
//! root to mount: the test is `#[ignore = "needs root"]`, run by `.ci/run` with `--ignored`
//! (without root it fails, saying why; it never passes having checked nothing).

use std::process::Command;

use memas_tests::{memas, scratch};

/// A tmpfs mounted at a scratch folder for the life of the value.
struct Tmpfs(std::path::PathBuf);

impl Tmpfs {
    fn mount(name: &str, size: &str) -> Option<Tmpfs> {
        let d = scratch(name);
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&d)
            .status()
            .is_ok_and(|s| s.success());
        ok.then_some(Tmpfs(d))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
#[ignore = "needs root"]
fn a_full_disk_stops_the_run_naming_the_file_and_nothing_panics() {
    let disk = Tmpfs::mount("full-disk", "3m")
        .expect("mounting a tmpfs needs root: this test is #[ignore = \"needs root\"]");
    let run = disk.0.join("run");
    let out = memas(&[
        "launch",
        "--missions",
        "20000",
        "--record",
        "--out",
        run.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert_ne!(out.status.code(), Some(101), "the launcher panicked: {err}");
    assert!(
        err.contains("No space left on device") && err.contains(run.to_str().unwrap()),
        "the message names the file: {err}"
    );
    // every process has ended (processes.json could not be written again with their exit
    // statuses: the disk is full); none panicked
    let procs: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("processes.json")).unwrap()).unwrap();
    for p in procs["processes"].as_array().unwrap() {
        assert!(
            !memas_tests::alive(p["pid"].as_u64().unwrap()),
            "{} survived",
            p["name"]
        );
        let log = std::fs::read_to_string(
            run.join("logs")
                .join(format!("{}.log", p["name"].as_str().unwrap())),
        )
        .unwrap_or_default();
        assert!(!log.contains("panicked"), "{}: {log}", p["name"]);
    }
    // no half-written file is left beside the files that were kept
    let temps: Vec<String> = std::fs::read_dir(&run)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert_eq!(temps, Vec::<String>::new());
}
