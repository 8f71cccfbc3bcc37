use super::*;

fn load(text: &str) -> Result<Hosts, Failure> {
    // a file of its own per call: the tests run at once
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let d = std::env::temp_dir().join(format!("memas-hosts-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join("hosts.toml");
    std::fs::write(&p, text).unwrap();
    let loaded = Hosts::load(&p, 3, 3);
    // nothing of a loaded file is read again: leave no folder behind in the temp dir
    std::fs::remove_dir_all(&d).unwrap();
    loaded
}

/// The error that loading `text` gives.
fn refusal(text: &str) -> String {
    load(text).unwrap_err().to_string()
}

#[test]
fn the_shipped_two_local_file_splits_the_world_and_navigators_from_the_predators() {
    let h = Hosts::load(&shipped_two_local(), 3, 3).unwrap();
    assert_eq!(h.placement, vec![0, 0, 0, 0, 1, 1, 1]);
    assert_eq!(
        h.zenoh_config, None,
        "the built-in settings: a copy works anywhere"
    );
    assert_eq!(h.host_of(4), "b");
}

#[test]
fn a_run_spans_no_more_hosts_than_a_heartbeat_answers() {
    let file = |hosts: usize| {
        let mut t = "[[host]]\nname = \"a\"\nruns = [\"world\", \"navigators\"]\n".to_string();
        for i in 1..hosts {
            t += &format!(
                "[[host]]\nname = \"h{i}\"\nruns = [\"predator-{}\"]\n",
                i - 1
            );
        }
        let p =
            std::env::temp_dir().join(format!("memas-hosts-{}-{hosts}.toml", std::process::id()));
        std::fs::write(&p, t).unwrap();
        let r = Hosts::load(&p, 1, hosts - 1).map_err(|e| e.to_string());
        std::fs::remove_file(&p).unwrap();
        r
    };
    assert!(file(MAX_ECHOES + 1).is_ok());
    let e = file(MAX_ECHOES + 2).unwrap_err();
    assert!(e.contains("66 hosts: a run spans at most 65"), "{e}");
}

#[test]
fn every_process_is_placed_once_and_errors_name_the_host_and_key() {
    let e = refusal("[[host]]\nname = \"a\"\nruns = [\"world\", \"navigators\"]\n");
    assert!(e.contains("predator-0 is on no host"), "{e}");
    let e = refusal(
        "[[host]]\nname = \"a\"\nruns = [\"world\", \"navigators\", \"predators\"]\n\
             [[host]]\nname = \"b\"\nruns = [\"predator-1\"]\n",
    );
    assert!(
        e.contains("host \"b\"") && e.contains("predator-1 is already on host \"a\""),
        "{e}"
    );
    let e = refusal("[[host]]\nname = \"a\"\nruns = [\"wrold\"]\n");
    assert!(e.contains("\"wrold\" is no process"), "{e}");
    let e = refusal("[[host]]\nname = \"a\"\nrun = [\"world\"]\n");
    assert!(e.contains("unknown field `run`"), "{e}");
    let e = refusal(
            "[[host]]\nname = \"a\"\nruns = [\"world\", \"navigators\", \"predators\"]\nconnect = [\"c\"]\n",
        );
    assert!(e.contains("neither a host"), "{e}");
    let e = refusal(
        "[[host]]\nname = \"a\"\nruns = [\"navigators\", \"predators\"]\n\
             [[host]]\nname = \"b\"\nruns = [\"world\"]\n",
    );
    assert!(e.contains("the world runs on the first host"), "{e}");
    let e = refusal(
        "[[host]]\nname = \"a\"\nruns = [\"world\", \"navigators\", \"predators\"]\n\
             [[host]]\nname = \"b\"\nruns = []\n",
    );
    assert!(e.contains("host \"b\": runs no process"), "{e}");
    let e =
        refusal("[[host]]\nname = \"a b\"\nruns = [\"world\", \"navigators\", \"predators\"]\n");
    assert!(
        e.contains("host \"a b\": a host's name is letters, digits and '-'"),
        "{e}"
    );
    let e = refusal(
        "[[host]]\nname = \"a\"\nruns = [\"world\", \"navigators\"]\n\
             [[host]]\nname = \"a\"\nruns = [\"predators\"]\n",
    );
    assert!(
        e.contains("host \"a\": two hosts have this name (hosts 1 and 2)"),
        "{e}"
    );
}

#[test]
fn port_zero_becomes_a_free_port_and_names_become_endpoints() {
    let mut h = load(
            "[[host]]\nname = \"a\"\nruns = [\"world\", \"navigators\"]\nlisten = [\"tcp/127.0.0.1:0\"]\n\
             [[host]]\nname = \"b\"\nruns = [\"predators\"]\nconnect = [\"a\"]\n",
        )
        .unwrap();
    h.bind().unwrap();
    let ep = &h.hosts[0].listen[0];
    assert!(
        ep.starts_with("tcp/127.0.0.1:") && !ep.ends_with(":0"),
        "{ep}"
    );
    assert_eq!(h.connect_of(1), vec![ep.clone()]);
}

#[test]
fn a_quic_endpoint_gets_a_free_port_or_without_tls_a_refusal_and_tls_is_refused() {
    let file = |proto: &str| {
        format!(
            "[[host]]\nname = \"a\"\nruns = [\"world\", \"navigators\"]\nlisten = \
                 [\"{proto}/127.0.0.1:0\"]\n[[host]]\nname = \"b\"\nruns = [\"predators\"]\n\
                 connect = [\"a\"]\n"
        )
    };
    if memas_bridge::TLS {
        let mut h = load(&file("quic")).unwrap();
        h.bind().unwrap();
        let ep = &h.hosts[0].listen[0];
        assert!(
            ep.starts_with("quic/127.0.0.1:") && !ep.ends_with(":0"),
            "{ep}"
        );
    } else {
        let e = refusal(&file("quic"));
        assert!(
            e.contains("host \"a\": listen: quic/127.0.0.1:0: this build has no QUIC")
                && e.contains("--features memas-bridge/tls"),
            "{e}"
        );
        let e = refusal(
            "[zenoh]\nrouter = [\"quic/127.0.0.1:7447\"]\n[[host]]\nname = \"a\"\nruns = \
                 [\"world\", \"navigators\", \"predators\"]\n",
        );
        assert!(
            e.contains("[zenoh] router: quic/127.0.0.1:7447: this build"),
            "{e}"
        );
    }
    // zenoh's tls/ link, in any build
    let e = refusal(&file("tls"));
    assert!(e.contains("eclipse-zenoh/zenoh#2557"), "{e}");
}

#[test]
fn a_bad_port_or_a_zenoh_file_that_is_not_there_is_refused_before_anything_starts() {
    let two = "[[host]]\nname = \"a\"\nruns = [\"world\", \"navigators\"]\nlisten = \
                   [\"tcp/127.0.0.1:99999\"]\n[[host]]\nname = \"b\"\nruns = [\"predators\"]\n\
                   connect = [\"a\"]\n";
    let e = refusal(two);
    assert!(
        e.contains("host \"a\": listen: tcp/127.0.0.1:99999: port \"99999\" is no port"),
        "{e}"
    );
    let e = refusal(&two.replace("connect = [\"a\"]", "connect = [\"tcp/127.0.0.1\"]"));
    assert!(e.contains("host \"a\": listen:"), "{e}");
    let ok = two.replace("99999", "0");
    let e = refusal(&ok.replace("connect = [\"a\"]", "connect = [\"tcp/127.0.0.1\"]"));
    assert!(
        e.contains("host \"b\": connect: tcp/127.0.0.1: no PROTOCOL/HOST:PORT"),
        "{e}"
    );
    // a copied hosts file whose zenoh file is not where its relative path says
    let e = refusal(&format!("[zenoh]\nconfig = \"nothere.json5\"\n{ok}"));
    assert!(
        e.contains("[zenoh] config = \"nothere.json5\"") && e.contains("relative to this file"),
        "{e}"
    );
    assert!(!e.contains(".rs:"), "zenoh's source location: {e}");
}

#[test]
fn with_a_router_every_bridge_goes_through_it_and_nowhere_else() {
    let shipped = shipped_two_local().with_file_name("two-local-router.toml");
    let h = Hosts::load(&shipped, 3, 3).unwrap();
    assert_eq!(h.router, vec!["tcp/127.0.0.1:7447".to_string()]);
    let c = h
        .bridge_command(1, Path::new("bridge"), "r", Path::new("i.toml"), 3)
        .unwrap();
    let args: Vec<String> = c.get_args().map(|a| a.to_string_lossy().into()).collect();
    let at = args.iter().position(|a| a == "--router").unwrap();
    assert_eq!(args[at + 1], "tcp/127.0.0.1:7447");
    assert!(
        !args.iter().any(|a| a == "--listen" || a == "--connect"),
        "{args:?}"
    );
    let e = refusal(
        "[zenoh]\nrouter = [\"tcp/127.0.0.1:7447\"]\n[[host]]\nname = \"a\"\nruns = \
             [\"world\", \"navigators\", \"predators\"]\nlisten = [\"tcp/127.0.0.1:0\"]\n",
    );
    assert!(e.contains("host \"a\": listen and connect"), "{e}");
    let e = refusal(
        "[zenoh]\nrouter = [\"localhost\"]\n[[host]]\nname = \"a\"\nruns = \
             [\"world\", \"navigators\", \"predators\"]\n",
    );
    assert!(
        e.contains("[zenoh] router: \"localhost\" is no endpoint"),
        "{e}"
    );
}
