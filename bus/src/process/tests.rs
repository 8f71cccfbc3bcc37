use super::*;

#[test]
fn this_process_has_cpu_time_and_resident_memory() {
    let busy: u64 = (0..20_000_000u64).fold(0, |a, x| a ^ x.wrapping_mul(31));
    assert_ne!(busy, 1);
    let s = proc_stats(std::process::id() as u64).expect("/proc of this process");
    assert!(s.rss_kib > 0 && s.peak_rss_kib >= s.rss_kib, "{s:?}");
    assert!(read_own_peak_rss_kib() >= s.peak_rss_kib, "{s:?}");
    let (first, again) = (own_peak_rss_kib(), own_peak_rss_kib());
    assert!(first > 0 && again >= first, "{first} then {again}");
    assert!(clock_ticks_per_second() >= 10);
    assert_eq!(proc_stats(u32::MAX as u64), None);
    let pss = pss_kib(std::process::id() as u64).expect("smaps_rollup of this process");
    assert!(pss > 0 && pss <= s.peak_rss_kib, "{pss} vs {s:?}");
}

#[test]
fn a_pinned_thread_and_what_it_starts_run_on_its_cpu_alone() {
    let cpus = allowed_cpus();
    assert!(!cpus.is_empty());
    let last = *cpus.last().unwrap();
    std::thread::spawn(move || {
        pin_this_thread(last).unwrap();
        assert_eq!(allowed_cpus(), [last]);
        let child = std::thread::spawn(allowed_cpus).join().unwrap();
        assert_eq!(child, [last], "a thread it starts inherits the mask");
    })
    .join()
    .unwrap();
    assert_eq!(allowed_cpus(), cpus, "other threads keep theirs");
    assert!(pin_this_thread(libc::CPU_SETSIZE as usize).is_err());
}

#[test]
fn the_open_files_limit_ends_at_the_hard_limit() {
    let soft = raise_open_files_limit();
    assert!(soft >= 64, "{soft}");
    assert_eq!(raise_open_files_limit(), soft);
}
