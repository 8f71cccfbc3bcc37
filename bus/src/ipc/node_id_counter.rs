use super::*;
use std::os::unix::fs::PermissionsExt;

/// What the launcher relies on to make a run's node-id counter owner-only before any child
/// starts (launch/src/run/in_process.rs): iceoryx2 0.10 creates it, 0666, with the prefix's first
/// node, and a later node leaves its mode alone.
#[test]
fn the_first_node_creates_the_counter_and_later_nodes_leave_its_mode() {
    let run = format!("{:x}", 0x5eed_0000 + std::process::id() as u64);
    let mut cfg = Config::default();
    set_prefix(&mut cfg, &run).unwrap();
    let prefix = prefix_of(&run);
    let counters = || -> Vec<std::path::PathBuf> {
        std::fs::read_dir("/dev/shm")
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                let n = p.file_name().unwrap().to_string_lossy();
                n.starts_with(&prefix) && n.ends_with("global_mgmt")
            })
            .collect()
    };
    assert!(counters().is_empty());
    let node = |label: &str| {
        IpcTransport::new(
            &cfg,
            &run,
            label,
            2,
            LoopTiming::default(),
            Membership::Observer,
        )
        .unwrap()
    };
    let first = node("first");
    let found = counters();
    assert_eq!(found.len(), 1, "{found:?}");
    let mode = || std::fs::metadata(&found[0]).unwrap().permissions().mode() & 0o777;
    assert_eq!(
        mode(),
        0o666,
        "iceoryx2 changed: revisit launch/src/run/iceoryx_files.rs owner_only"
    );
    std::fs::set_permissions(&found[0], std::fs::Permissions::from_mode(0o600)).unwrap();
    let second = node("second");
    assert_eq!(mode(), 0o600);
    drop((first, second));
    let _ = std::fs::remove_file(&found[0]);
}
