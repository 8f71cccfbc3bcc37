use super::*;

/// `openssl ARGS` in `dir`, which must succeed.
fn openssl(dir: &Path, args: &[&str]) {
    let o = std::process::Command::new("openssl")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("openssl (the TLS tests make their certificates with it)");
    assert!(
        o.status.success(),
        "openssl {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A certificate authority, and certificates it signed: `router` for localhost and
/// 127.0.0.1, `bridge` for a client; and `stray`, a client of another authority.
fn certificates(dir: &Path) {
    let ec = [
        "-newkey",
        "ec",
        "-pkeyopt",
        "ec_paramgen_curve:prime256v1",
        "-nodes",
    ];
    for ca in ["ca", "stray-ca"] {
        let (key, pem, subj) = (
            format!("{ca}.key"),
            format!("{ca}.pem"),
            format!("/CN={ca}"),
        );
        let mut a = vec!["req", "-x509", "-days", "2", "-subj", &subj];
        a.extend(ec);
        a.extend(["-keyout", &key, "-out", &pem]);
        openssl(dir, &a);
    }
    std::fs::write(
        dir.join("router.ext"),
        "subjectAltName=DNS:localhost,IP:127.0.0.1\n",
    )
    .unwrap();
    std::fs::write(dir.join("client.ext"), "extendedKeyUsage=clientAuth\n").unwrap();
    for (name, ca, ext) in [
        ("router", "ca", "router.ext"),
        ("bridge", "ca", "client.ext"),
        ("stray", "stray-ca", "client.ext"),
    ] {
        let (key, csr, pem) = (
            format!("{name}.key"),
            format!("{name}.csr"),
            format!("{name}.pem"),
        );
        let subj = format!("/CN={name}");
        let mut a = vec!["req", "-subj", &subj, "-keyout", &key, "-out", &csr];
        a.extend(ec);
        openssl(dir, &a);
        let (ca_pem, ca_key) = (format!("{ca}.pem"), format!("{ca}.key"));
        openssl(
            dir,
            &[
                "x509",
                "-req",
                "-days",
                "2",
                "-in",
                &csr,
                "-CA",
                &ca_pem,
                "-CAkey",
                &ca_key,
                "-CAcreateserial",
                "-extfile",
                ext,
                "-out",
                &pem,
            ],
        );
    }
}

/// A zenoh file: no multicast, and these TLS settings (file names in `dir`).
fn zenoh_file(dir: &Path, name: &str, tls: &[(&str, &str)]) -> PathBuf {
    let fields: Vec<String> = tls
        .iter()
        .map(|(k, v)| {
            if *v == "true" {
                format!("{k}: true")
            } else {
                format!("{k}: {:?}", dir.join(v).display().to_string())
            }
        })
        .collect();
    let p = dir.join(name);
    std::fs::write(
        &p,
        format!(
            "{{ scouting: {{ multicast: {{ enabled: false }} }}, transport: {{ link: {{ tls: \
                 {{ {} }} }} }} }}\n",
            fields.join(", ")
        ),
    )
    .unwrap();
    p
}

#[test]
fn over_a_mutual_tls_router_a_run_keeps_its_digest_and_no_stranger_without_a_certificate_connects()
{
    let dir = scratch("hosts-tls-certs");
    certificates(&dir);
    let router_cfg = zenoh_file(
        &dir,
        "router.json5",
        &[
            ("root_ca_certificate", "ca.pem"),
            ("listen_private_key", "router.key"),
            ("listen_certificate", "router.pem"),
            ("enable_mtls", "true"),
        ],
    );
    let client = |name: &str, ca: &str, cert: Option<&str>| {
        let (key, pem) = cert.map_or((String::new(), String::new()), |c| {
            (format!("{c}.key"), format!("{c}.pem"))
        });
        let mut v = vec![("root_ca_certificate", ca), ("enable_mtls", "true")];
        if cert.is_some() {
            v.extend([("connect_private_key", key.as_str())]);
            v.extend([("connect_certificate", pem.as_str())]);
        }
        zenoh_file(&dir, name, &v)
    };
    let bridge_cfg = client("bridge.json5", "ca.pem", Some("bridge"));
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut router = spawn_job(&[
        "router",
        "--listen",
        &format!("quic/127.0.0.1:{port}"),
        "--zenoh-config",
        router_cfg.to_str().unwrap(),
    ]);
    {
        use std::io::BufRead;
        let out = router.child.stdout.take().unwrap();
        let first = std::io::BufReader::new(out).lines().next();
        let first = first.and_then(Result::ok).unwrap_or_default();
        assert!(first.contains("listening on"), "the router said {first:?}");
    }
    let ep = format!("quic/localhost:{port}");
    let hosts = dir.join("tls.toml");
    std::fs::write(
        &hosts,
        format!(
            "[zenoh]\nconfig = {:?}\nrouter = [{ep:?}]\n\n[[host]]\nname = \"a\"\nruns = \
                 [\"world\", \"navigators\"]\n\n[[host]]\nname = \"b\"\nruns = [\"predators\"]\n",
            bridge_cfg.display()
        ),
    )
    .unwrap();
    let d = scratch("hosts-tls");
    let mut job = launch_over(&hosts, "150", &d, &["--seed", "5"]);
    let (status, err) = wait_exit(&mut job.child, 180);
    assert!(status.success(), "{err}");
    let r = run_summary("hosts-tls-run", &["--missions", "150", "--seed", "5"]);
    assert_eq!(summary(&d)["digest"], r["digest"]);
    // a client that trusts the router but shows no certificate, or one of another
    // authority, is not let in: the router's mutual TLS is its access control
    for (name, cert) in [("bare.json5", None), ("stray.json5", Some("stray"))] {
        let cfg = client(name, "ca.pem", cert);
        let o = std::process::Command::new(memas_tests::bin("memas-zenoh-spray"))
            .args(["--router", &ep, "--run-id", "0123456789ab", "--frames", "1"])
            .arg("--zenoh-config")
            .arg(&cfg)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && e.contains("Unable to connect"),
            "{name}: {e}"
        );
    }
    router.signal("-INT");
    let _ = wait_exit(&mut router.child, 30);
}
