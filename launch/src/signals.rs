//! Ctrl-C (SIGINT), SIGTERM and SIGHUP (a closed terminal) for the launcher: caught on a small tokio runtime in its own
//! thread, turned into a flag the supervision loop polls, so the launcher can stop every child
//! and clean up instead of dying first.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// The flag, set once a termination signal has arrived (installed on first call).
pub fn interrupted() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let rt = match tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
            {
                Ok(rt) => rt,
                Err(_) => return,
            };
            rt.block_on(async move {
                use tokio::signal::unix::{signal, SignalKind};
                let (Ok(mut int), Ok(mut term), Ok(mut hup)) = (
                    signal(SignalKind::interrupt()),
                    signal(SignalKind::terminate()),
                    signal(SignalKind::hangup()),
                ) else {
                    let _ = ready_tx.send(());
                    return;
                };
                let _ = ready_tx.send(());
                tokio::select! {
                    _ = int.recv() => {}
                    _ = term.recv() => {}
                    _ = hup.recv() => {}
                }
                f.store(true, Ordering::SeqCst);
                // a second Ctrl-C while the first is being handled (a slow stop, a long
                // training) ends the command at once; its processes die with it
                // (PR_SET_PDEATHSIG)
                tokio::select! {
                    _ = int.recv() => {}
                    _ = term.recv() => {}
                }
                eprintln!("interrupted again: stopping at once");
                std::process::exit(130);
            });
        });
        let _ = ready_rx.recv();
        flag
    })
    .clone()
}
