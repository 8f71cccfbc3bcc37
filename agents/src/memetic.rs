//! The memetic operators of MeMAS (spec/algorithms.md §4), each a pure function.

use memas_world::{Action, ActionSet};
use rand::Rng;

/// Meme selection: the teacher of navigator `me` is the fittest other navigator, only if it
/// is strictly fitter than `me` by more than `margin` (spec §4: `margin` = 0); ties go to the
/// lowest index.
pub fn meme_selection(fitness: &[f64], me: usize, margin: f64) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (j, &f) in fitness.iter().enumerate() {
        if j == me {
            continue;
        }
        if best.is_none_or(|b| f > fitness[b]) {
            best = Some(j);
        }
    }
    best.filter(|&b| {
        fitness
            .get(me)
            .is_some_and(|&mine| fitness[b] > mine + margin)
    })
}

/// Meme variation: with probability `variation_prob`, replace the demonstrated action by one
/// drawn uniformly from the student's valid actions (spec §4, "innovation tendency").
pub fn meme_variation(
    action: Action,
    valid: ActionSet,
    variation_prob: f64,
    rng: &mut impl Rng,
) -> Action {
    if !valid.is_empty() && meme_varies(variation_prob, rng) {
        valid
            .nth(rng.random_range(0..valid.len()))
            .unwrap_or(action)
    } else {
        action
    }
}

/// Whether a demonstration is varied this time: one draw from the student's variation
/// stream, true with probability `variation_prob`.
pub fn meme_varies(variation_prob: f64, rng: &mut impl Rng) -> bool {
    rng.random::<f64>() < variation_prob
}

/// Fitness: the success rate over the window of recent missions (or since the start).
pub fn fitness(recent: impl ExactSizeIterator<Item = bool>) -> f64 {
    let n = recent.len();
    if n == 0 {
        return 0.0;
    }
    recent.filter(|s| *s).count() as f64 / n as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn no_teacher_for_the_fittest_or_on_ties_with_self() {
        assert_eq!(meme_selection(&[0.5, 0.2, 0.1], 0, 0.0), None);
        assert_eq!(meme_selection(&[0.5, 0.5, 0.1], 1, 0.0), None);
        assert_eq!(meme_selection(&[0.0, 0.0, 0.0], 2, 0.0), None);
    }

    #[test]
    fn the_teacher_is_the_fittest_other_lowest_index_on_ties() {
        assert_eq!(meme_selection(&[0.1, 0.4, 0.4], 0, 0.0), Some(1));
        assert_eq!(meme_selection(&[0.3, 0.2, 0.9], 1, 0.0), Some(2));
        // a margin: only a clearly fitter navigator teaches
        assert_eq!(meme_selection(&[0.3, 0.25, 0.33], 1, 0.1), None);
        assert_eq!(meme_selection(&[0.3, 0.25, 0.36], 1, 0.1), Some(2));
    }

    #[test]
    fn variation_frequency_is_within_binomial_bounds() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let valid = ActionSet::ALL;
        let n = 10_000;
        let mut changed_draws = 0;
        for _ in 0..n {
            // a variation redraws uniformly over 5 actions, so 4/5 of them change the action
            if meme_variation(Action::FRONT, valid, 0.1, &mut rng) != Action::FRONT {
                changed_draws += 1;
            }
        }
        // expected 0.1 · 0.8 · n = 800; sd = sqrt(n p (1 − p)) ≈ 27.1; 4 sd bounds
        assert!((692..=908).contains(&changed_draws), "{changed_draws}");
        // with one valid action a variation cannot change anything
        let one = ActionSet::from_bits(1 << 2);
        assert!(
            (0..1000).all(|_| meme_variation(Action::FRONT, one, 1.0, &mut rng) == Action::FRONT)
        );
    }

    /// The draw both variation readings share (`own` hands the step back on it).
    #[test]
    fn a_variation_happens_within_binomial_bounds() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        let n = 10_000;
        let varied = (0..n).filter(|_| meme_varies(0.1, &mut rng)).count();
        // expected 1000; sd = sqrt(n · 0.1 · 0.9) = 30; 4 sd bounds
        assert!((880..=1120).contains(&varied), "{varied}");
        assert!(!(0..1000).any(|_| meme_varies(0.0, &mut rng)));
        assert!((0..1000).all(|_| meme_varies(1.0, &mut rng)));
    }

    #[test]
    fn fitness_is_the_success_rate() {
        assert_eq!(fitness([true, false, true, true].into_iter()), 0.75);
        assert_eq!(fitness(std::iter::empty::<bool>()), 0.0);
    }
}
