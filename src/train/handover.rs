//! Demonstrations that hand over mid-episode (`train.demo_handover_steps`): the
//! reference drives a demonstration world's episode for a drawn number of steps, then
//! the actor takes it on from that state, so the actor practises the later phases of a
//! task from the states the reference reaches, long before it reaches them itself.

use crate::config::Config;
use crate::seed;
use rand::Rng;

/// The step at which the episode starting after the run's `episode`-th hands over from
/// the reference to the actor: uniform in `0..=train.demo_handover_steps`, drawn from
/// the root seed and the episode count, so a resumed run draws the same.
pub fn handover_step(cfg: &Config, episode: u64) -> usize {
    seed::rng(cfg.seed, "handover", episode).random_range(0..=cfg.train.demo_handover_steps)
}

/// The handover steps of the first episodes of the `demo_worlds` worlds, drawn as if
/// world `i` had just ended episode `u64::MAX - i`, a count no run reaches, so no
/// first draw repeats a later one.
pub fn first_handovers(cfg: &Config) -> Vec<usize> {
    (0..cfg.train.demo_worlds)
        .map(|i| handover_step(cfg, u64::MAX - i as u64))
        .collect()
}

/// The worlds among the first `demos` whose running episode the reference drives: all
/// of them without handover (`handover_at` empty), else those whose episode has played
/// fewer steps (`lengths`) than its handover step.
pub fn demonstrated_worlds(demos: usize, lengths: &[usize], handover_at: &[usize]) -> Vec<usize> {
    if handover_at.is_empty() {
        return (0..demos).collect();
    }
    (0..demos)
        .filter(|&i| matches!((lengths.get(i), handover_at.get(i)), (Some(l), Some(at)) if l < at))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_world_is_demonstrated_until_its_handover_step() {
        // World 0 hands over at 3, world 1 at 0 (the actor from the start), world 2 at 10.
        let at = [3, 0, 10];
        assert_eq!(demonstrated_worlds(3, &[0, 0, 0], &at), vec![0, 2]);
        assert_eq!(demonstrated_worlds(3, &[2, 5, 9], &at), vec![0, 2]);
        assert_eq!(
            demonstrated_worlds(3, &[3, 5, 10], &at),
            Vec::<usize>::new()
        );
        // Only the demonstration worlds, whatever the others' lengths.
        assert_eq!(demonstrated_worlds(1, &[0, 0, 0, 0], &at), vec![0]);
        // Without handover every demonstration world is driven whole.
        assert_eq!(demonstrated_worlds(2, &[400, 599, 0], &[]), vec![0, 1]);
    }

    #[test]
    fn handover_steps_cover_the_range_and_repeat_for_the_same_seed() {
        let mut cfg = Config::default();
        cfg.train.demo_worlds = 2;
        cfg.train.demo_handover_steps = 7;
        let draws: Vec<usize> = (0..400).map(|e| handover_step(&cfg, e)).collect();
        assert!(draws.iter().all(|&h| h <= 7));
        for h in 0..=7 {
            assert!(draws.contains(&h), "{h} never drawn");
        }
        assert_eq!(
            draws,
            (0..400).map(|e| handover_step(&cfg, e)).collect::<Vec<_>>()
        );
        cfg.seed += 1;
        assert_ne!(
            draws,
            (0..400).map(|e| handover_step(&cfg, e)).collect::<Vec<_>>()
        );
        assert_eq!(first_handovers(&cfg).len(), 2);
    }
}
