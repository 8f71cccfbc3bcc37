//! Criterion benches of FALCON's hot path: the one-pass readout of Q(s, ·) against the
//! 2008 code's five separate scans, and a full decision (readout + learn), by F2 size.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use memas_agents::bench_support::{falcon_with_nodes, random_classic_state};
use memas_world::Action;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn readout(c: &mut Criterion) {
    let mut g = c.benchmark_group("falcon_readout");
    for &n in &[100usize, 1000, 5000] {
        let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
        let f = falcon_with_nodes(n, &mut rng);
        let states: Vec<Vec<f64>> = (0..256).map(|_| random_classic_state(&mut rng)).collect();
        let mut k = 0;
        g.bench_with_input(BenchmarkId::new("one_pass", n), &n, |b, _| {
            b.iter(|| {
                let mut q = [0.0; 5];
                f.q_values(&states[k % states.len()], &mut q);
                k += 1;
                q
            })
        });
        g.bench_with_input(BenchmarkId::new("five_scans", n), &n, |b, _| {
            b.iter(|| {
                let s = &states[k % states.len()];
                k += 1;
                Action::all().map(|a| f.predict_q(s, a)).sum::<f64>()
            })
        });
    }
    g.finish();
}

fn decision(c: &mut Criterion) {
    let mut g = c.benchmark_group("falcon_decision");
    for &n in &[100usize, 1000, 5000] {
        let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
        let mut f = falcon_with_nodes(n, &mut rng);
        let states: Vec<Vec<f64>> = (0..256).map(|_| random_classic_state(&mut rng)).collect();
        let mut k = 0;
        g.bench_with_input(BenchmarkId::new("readout_and_learn", n), &n, |b, _| {
            b.iter(|| {
                let s = &states[k % states.len()];
                k += 1;
                let mut q = [0.0; 5];
                f.q_values(s, &mut q);
                let a = Action::new((k % 5) as u8).unwrap();
                f.learn(s, a, q[a.index()]);
            })
        });
    }
    g.finish();
}

criterion_group!(benches, readout, decision);
criterion_main!(benches);
