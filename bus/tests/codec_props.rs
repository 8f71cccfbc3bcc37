//! Property tests of the one codec (issue 7): every message kind survives a round trip, and
//! no byte string makes a decoder panic.

use memas_bus::codec::{decode, encode, Header};
use memas_bus::messages::*;
use proptest::prelude::*;
use serde::{de::DeserializeOwned, Serialize};

fn header() -> impl Strategy<Value = Header> {
    (
        any::<u64>(),
        any::<u32>(),
        any::<u16>(),
        any::<u64>(),
        any::<u32>(),
    )
        .prop_map(|(r, s, k, m, t)| Header::new(r, s, k, m, t))
}

fn floats(n: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-1e6f64..1e6, 0..n)
}

fn snapshot() -> impl Strategy<Value = SnapshotMsg> {
    (
        1i32..40,
        1i32..40,
        prop::collection::vec((0i32..40, 0i32..40), 0..8),
        (0i32..40, 0i32..40),
        prop::collection::vec(
            (0u8..2, 0i32..40, 0i32..40, 0u8..8, 0u8..6).prop_map(
                |(role, x, y, heading, ended)| BodyMsg {
                    role,
                    x,
                    y,
                    heading,
                    ended,
                },
            ),
            0..8,
        ),
    )
        .prop_map(|(width, height, mines, flag, bodies)| SnapshotMsg {
            width,
            height,
            mines,
            flag,
            bodies,
        })
}

fn round_trip<T: Serialize + DeserializeOwned + PartialEq + std::fmt::Debug>(h: Header, body: T) {
    let f = encode(&h, &body).unwrap();
    let (h2, b2): (Header, T) = decode(&f).unwrap();
    assert_eq!((h, body), (h2, b2));
}

proptest! {
    #[test]
    fn hello_act_demo_control_round_trip(
        h in header(),
        role in any::<u8>(),
        pid in any::<u32>(),
        a in any::<u8>(),
        corr in any::<u64>(),
        bye in any::<bool>(),
    ) {
        round_trip(h, Hello { role, pid, setting_up: pid as u64 * 3 });
        round_trip(h, Act { action: a });
        round_trip(h, Demo { corr, action: a, allowed: role, predicted: vec![(corr as u32, a); (role % 17) as usize] });
        round_trip(h, if bye { Control::Bye } else { Control::Shutdown });
    }

    #[test]
    fn obs_round_trips(
        h in header(),
        active in any::<bool>(),
        reward in -1e3f64..1e3,
        transition in any::<u8>(),
        outcome in any::<u8>(),
        state in floats(40),
        valid in any::<u8>(),
        snap in prop::option::of(snapshot()),
        rounds in prop::collection::vec(
            (any::<u64>(), any::<u32>(), prop::collection::vec(any::<u32>(), 0..6)),
            0..4,
        ),
    ) {
        let prev_rounds = rounds
            .into_iter()
            .map(|(mission, step, navigators)| Round { mission, step, navigators })
            .collect();
        round_trip(h, Obs { active, reward, transition, outcome, state, valid, prev_rounds, snapshot: snap });
    }

    #[test]
    fn report_and_status_round_trip(
        h in header(),
        x in -1e3f64..1e3,
        n in any::<u64>(),
        k in any::<u32>(),
        conf in prop::collection::vec(-100i32..=100, 0..8),
        role in "[a-z]{0,12}",
        done in any::<bool>(),
        snap in snapshot(),
    ) {
        round_trip(h, Report {
            fitness: x,
            codes: k,
            demos_requested: n,
            demos_received: n / 2,
            demos_served: n / 3,
            rejected_frames: n / 5,
            eps_action: x / 7.0,
            cq: x,
            aq: -x,
            bq: x * 2.0,
            tuples_merged: n / 11,
            predictions: n / 13,
            prediction_s: x.abs(),
            train_s: x.abs() / 3.0,
            prediction_hits: n / 17,
            prediction_misses: n / 19,
            confidences: conf,
            peak_rss_kib: n / 23,
            rejected_by: vec![(format!("sim/agent/{k}/obs: stale"), n / 29)],
            moves_checked: n / 37,
            moves_hit: n / 41,
            model_moves_checked: vec![n / 43; (k % 7) as usize],
            model_moves_hit: vec![n / 47; (k % 7) as usize],
            confusion: (0..25).map(|i| n / (i + 1)).collect(),
            observed_moves: n / 53,
            skipped_moves: n / 59,
            online_checked: n / 61,
            online_hits: n / 67,
            online_part_checked: vec![n / 71; 3],
            online_part_hit: vec![n / 73; 3],
            last_step: k / 7,
            last_snapshot: done.then_some(snap),
            taught_moves: n / 79,
            taught_refused: n / 83,
            online_resets: n / 89,
            teaches: done,
        });
        round_trip(h, Status {
            role,
            id: k,
            pid: k / 2,
            mission: n,
            step: k / 3,
            success_rate: x,
            codes: k / 5,
            demos_served: n / 7,
            demos_received: n / 9,
            rejected_frames: n / 11,
            done,
            rejected_by: vec![("sim/reports: body".into(), n / 31)],
            confidences: vec![k as i32 % 201 - 100; (k % 4) as usize],
            moves_checked: n / 3,
            moves_hit: n / 5,
        });
    }

    #[test]
    fn demo_request_and_tuples_round_trip(
        h in header(),
        corr in any::<u64>(),
        teacher in any::<u32>(),
        state in floats(40),
        valid in any::<u8>(),
        snap in prop::option::of(snapshot()),
        tuples in prop::collection::vec((floats(40), any::<u8>(), 0f64..1.0), 0..5),
    ) {
        round_trip(h, DemoRequest { corr, teacher, state, valid, snapshot: snap });
        let tuples = tuples
            .into_iter()
            .map(|(state, action, q)| Tuple { state, action, q })
            .collect();
        round_trip(h, Tuples { tuples });
    }

    /// Decoding is total: any bytes, and any corruption of a valid frame, give a message or
    /// an error — never a panic or a huge allocation.
    #[test]
    fn no_bytes_make_a_decoder_panic(
        bytes in prop::collection::vec(any::<u8>(), 0..300),
        flip in any::<(usize, u8)>(),
        h in header(),
        state in floats(40),
    ) {
        let _ = decode::<Hello>(&bytes);
        let _ = decode::<Obs>(&bytes);
        let _ = decode::<Act>(&bytes);
        let _ = decode::<Report>(&bytes);
        let _ = decode::<DemoRequest>(&bytes);
        let _ = decode::<Demo>(&bytes);
        let _ = decode::<Control>(&bytes);
        let _ = decode::<Status>(&bytes);
        let _ = decode::<Tuples>(&bytes);
        let _ = memas_bus::messages::decode_any(&bytes);
        let obs = Obs {
            active: true,
            reward: 0.0,
            transition: 0,
            outcome: 0,
            state,
            valid: 31,
            prev_rounds: vec![],
            snapshot: None,
        };
        let mut f = encode(&h, &obs).unwrap();
        let k = flip.0 % f.len();
        f[k] ^= flip.1 | 1;
        let _ = decode::<Obs>(&f);
        let _ = memas_bus::messages::decode_any(&f);
    }
}
