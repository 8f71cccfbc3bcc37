use super::*;

fn peer(aq: f64, bq: f64) -> Peer {
    Peer {
        aq,
        bq,
        ..Peer::default()
    }
}

#[test]
fn ae_never_takes_an_advisor_that_cannot_teach() {
    let mine = AeState::default();
    let mut peers = [peer(0.0, 0.0), peer(0.4, 0.9), peer(0.6, 0.5)];
    assert_eq!(ae_advisor(0, &mine, &peers, 0.3), Some(2));
    peers[2].teaches = false;
    assert_eq!(ae_advisor(0, &mine, &peers, 0.3), Some(1));
}

#[test]
fn ae_accepts_only_a_clearly_better_advisor() {
    let mine = AeState {
        cq: 0.2,
        aq: 0.2,
        bq: 0.3,
        ..AeState::default()
    };
    // advisor 2 has the best aq; 0.2 < 0.7 · 0.6 and 0.3 < 0.5: accepted
    assert_eq!(
        ae_advisor(
            0,
            &mine,
            &[peer(0.2, 0.3), peer(0.4, 0.9), peer(0.6, 0.5)],
            0.3
        ),
        Some(2)
    );
    // not clearly better: 0.2 < 0.7 · 0.25 fails
    assert_eq!(
        ae_advisor(0, &mine, &[peer(0.2, 0.3), peer(0.25, 0.9)], 0.3),
        None
    );
    // better on average but not on best quality
    assert_eq!(
        ae_advisor(0, &mine, &[peer(0.2, 0.3), peer(0.6, 0.3)], 0.3),
        None
    );
}

#[test]
fn ae_qualities_follow_the_epoch_rules() {
    let mut n = Navigator::new(
        0,
        1,
        &StateLayout::adapted(),
        NavigatorSpec {
            social: Social::Ae,
            ..NavigatorSpec::default()
        },
    );
    for k in 0..10 {
        n.end_mission(k < 4);
    }
    assert!((n.ae.cq - 0.4).abs() < 1e-12);
    assert!((n.ae.aq - 0.3 * 0.4).abs() < 1e-12);
    assert!((n.ae.bq - 0.4).abs() < 1e-12);
    for _ in 0..10 {
        n.end_mission(false);
    }
    assert_eq!(n.ae.cq, 0.0);
    assert!((n.ae.aq - 0.7 * 0.12).abs() < 1e-12);
    assert!((n.ae.bq - 0.99 * 0.4).abs() < 1e-12);
}
