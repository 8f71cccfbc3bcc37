//! What a frame's tag costs (issue 33 item 2): HMAC-SHA-256 truncated to 16 bytes (the run's
//! tag, `memas_bus::auth`) against keyed BLAKE3, SipHash-2-4 with a 128-bit output, and
//! AES-128-CMAC, each over the service's name and a frame of the sizes the run's services
//! carry: an action (≈ 40 bytes), a demonstration (≈ 100), an observation or a report (≈ 300 to
//! 1 000), a PTL tuple set (≈ 2 000 to 4 000). `cargo bench -p memas-bus --bench tags`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::hint::black_box;

use aes::Aes128;
use cmac::{Cmac, Mac as _};
use memas_bus::auth::RunKey;
use siphasher::sip128::{Hasher128, SipHasher24};
use std::hash::Hasher;

const SERVICE: &str = "sim/agent/3/obs";
const SIZES: [usize; 5] = [40, 100, 300, 1000, 4000];

fn tags(c: &mut Criterion) {
    let key = RunKey::generate().expect("a key");
    let k32 = [7u8; 32];
    let k16 = [7u8; 16];
    let blake = blake3::Hasher::new_keyed(&k32);
    let cmac = <Cmac<Aes128> as cmac::Mac>::new_from_slice(&k16).expect("16-byte key");
    let mut g = c.benchmark_group("tag");
    for n in SIZES {
        let frame: Vec<u8> = (0..n).map(|i| (i * 31 % 251) as u8).collect();
        g.throughput(Throughput::Bytes(n as u64));
        g.bench_with_input(BenchmarkId::new("hmac-sha256", n), &frame, |b, f| {
            b.iter(|| key.tag(black_box(SERVICE), black_box(f)))
        });
        g.bench_with_input(BenchmarkId::new("blake3-keyed", n), &frame, |b, f| {
            b.iter(|| {
                let mut h = blake.clone();
                h.update(&(SERVICE.len() as u32).to_le_bytes());
                h.update(SERVICE.as_bytes());
                h.update(black_box(f));
                let mut t = [0u8; 16];
                h.finalize_xof().fill(&mut t);
                t
            })
        });
        g.bench_with_input(BenchmarkId::new("siphash24-128", n), &frame, |b, f| {
            b.iter(|| {
                let mut h = SipHasher24::new_with_key(&k16);
                h.write(&(SERVICE.len() as u32).to_le_bytes());
                h.write(SERVICE.as_bytes());
                h.write(black_box(f));
                h.finish128().as_bytes()
            })
        });
        g.bench_with_input(BenchmarkId::new("aes128-cmac", n), &frame, |b, f| {
            b.iter(|| {
                let mut m = cmac.clone();
                m.update(&(SERVICE.len() as u32).to_le_bytes());
                m.update(SERVICE.as_bytes());
                m.update(black_box(f));
                m.finalize().into_bytes()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, tags);
criterion_main!(benches);
