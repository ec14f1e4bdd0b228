//! The pick's per-episode perturbations (`[randomize]`): each episode's brick, frictions
//! and grip force drawn around the configured ones, a control latency, and noise on the
//! observed joint angles. Drawn from the world's own stream, so an episode of a given
//! seed is perturbed the same way every time.

use crate::config::{Config, RandomizeConfig};
use crate::seed::{self, Rng};
use crate::task::reach::PhysicalBrick;
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};
use std::collections::VecDeque;

/// One world's perturbations: the current episode's latency, the actions in flight and
/// the joint-angle noise of the current observation.
pub struct Randomizer {
    cfg: RandomizeConfig,
    rng: Rng,
    latency: usize,
    in_flight: VecDeque<Vec<f32>>,
    joint_noise: Vec<f64>,
}

impl Randomizer {
    /// The perturbations of a world seeded with `world_seed`, or `None` when
    /// `[randomize]` is off.
    pub fn new(cfg: &RandomizeConfig, world_seed: u64) -> Option<Self> {
        cfg.enabled.then(|| Randomizer {
            cfg: cfg.clone(),
            rng: seed::rng(world_seed, "randomize", 0),
            latency: 0,
            in_flight: VecDeque::new(),
            joint_noise: Vec::new(),
        })
    }

    /// Draw the next episode: its brick and gripper around `base`'s, and its latency
    /// (no action in flight yet).
    pub fn next_episode(&mut self, base: &Config) -> PhysicalBrick {
        let (r, rng) = (&self.cfg, &mut self.rng);
        let mut grasp = base.grasp.clone();
        grasp.pad_brick_friction *= uniform(rng, r.pad_friction_scale);
        grasp.support_brick_friction *= uniform(rng, r.support_friction_scale);
        grasp.brick_density_kg_m3 *= uniform(rng, r.brick_mass_scale);
        grasp.grip_force_n *= uniform(rng, r.grip_force_scale);
        let d = r.brick_size_mm;
        let size_mm = base.task.brick_size_mm.map(|s| s + uniform(rng, [-d, d]));
        // The mass scale is of the nominal brick's mass: a larger drawn brick keeps the
        // drawn mass, not more.
        let volume = |s: [f64; 3]| s.iter().product::<f64>();
        grasp.brick_density_kg_m3 *= volume(base.task.brick_size_mm) / volume(size_mm);
        let [lo, hi] = r.latency_steps;
        self.latency = rng.random_range(lo..=hi);
        self.in_flight.clear();
        PhysicalBrick { grasp, size_mm }
    }

    /// The control latency of the current episode, steps.
    pub fn latency(&self) -> usize {
        self.latency
    }

    /// The action the arm receives now when the policy chooses `action`: the one chosen
    /// `latency` steps ago, or all zeros (hold the joints, gripper open) before the
    /// first arrives.
    pub fn delay(&mut self, action: &[f32]) -> Vec<f32> {
        self.in_flight.push_back(action.to_vec());
        if self.in_flight.len() > self.latency {
            self.in_flight
                .pop_front()
                .unwrap_or_else(|| vec![0.0; action.len()])
        } else {
            vec![0.0; action.len()]
        }
    }

    /// Draw the noise of the next observation's `dof` joint angles, rad.
    pub fn draw_joint_noise(&mut self, dof: usize) {
        let sigma = self.cfg.joint_noise_deg.to_radians();
        self.joint_noise = (0..dof)
            .map(|_| {
                let z: f64 = StandardNormal.sample(&mut self.rng);
                z * sigma
            })
            .collect();
    }

    /// The current observation's joint-angle noise, rad (empty before the first draw).
    pub fn joint_noise(&self) -> &[f64] {
        &self.joint_noise
    }
}

/// A draw from `[lo, hi]` (`lo` itself when the range is a point).
fn uniform(rng: &mut Rng, [lo, hi]: [f64; 2]) -> f64 {
    if hi > lo {
        rng.random_range(lo..=hi)
    } else {
        lo
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on() -> Config {
        let mut cfg = Config::default();
        cfg.randomize.enabled = true;
        cfg
    }

    #[test]
    fn off_by_default_and_every_draw_within_its_range() {
        assert!(Randomizer::new(&Config::default().randomize, 1).is_none());
        let cfg = on();
        let mut r = Randomizer::new(&cfg.randomize, 1).expect("on");
        let g = &cfg.grasp;
        let nominal_mass = g.brick_mass_kg(cfg.task.brick_size_mm);
        let (mut lat, mut fr) = (vec![], vec![]);
        for _ in 0..500 {
            let p = r.next_episode(&cfg);
            let f = p.grasp.pad_brick_friction / g.pad_brick_friction;
            assert!((0.5..=1.5).contains(&f), "{f}");
            let s = p.grasp.support_brick_friction / g.support_brick_friction;
            assert!((0.5..=1.5).contains(&s), "{s}");
            let m = p.grasp.brick_mass_kg(p.size_mm) / nominal_mass;
            assert!((0.7 - 1e-9..=1.3 + 1e-9).contains(&m), "mass x{m}");
            let k = p.grasp.grip_force_n / g.grip_force_n;
            assert!((0.8..=1.2).contains(&k), "{k}");
            for (a, b) in p.size_mm.iter().zip(cfg.task.brick_size_mm) {
                assert!((a - b).abs() <= 2.0, "{a} vs {b}");
            }
            assert!(r.latency() <= 2);
            lat.push(r.latency());
            fr.push(f);
        }
        for l in 0..=2 {
            assert!(lat.contains(&l), "latency {l} never drawn");
        }
        assert!(fr.iter().any(|f| *f < 0.7) && fr.iter().any(|f| *f > 1.3));
    }

    #[test]
    fn the_same_world_seed_draws_the_same_episodes() {
        let cfg = on();
        let draw = |seed| {
            let mut r = Randomizer::new(&cfg.randomize, seed).expect("on");
            (0..5).map(|_| r.next_episode(&cfg)).collect::<Vec<_>>()
        };
        assert_eq!(draw(3), draw(3));
        assert_ne!(draw(3), draw(4));
    }

    #[test]
    fn a_latency_of_two_applies_each_action_two_steps_later() {
        let mut cfg = on();
        cfg.randomize.latency_steps = [2, 2];
        let mut r = Randomizer::new(&cfg.randomize, 5).expect("on");
        r.next_episode(&cfg);
        let applied: Vec<Vec<f32>> = (1..=4).map(|i| r.delay(&[i as f32, 0.5])).collect();
        assert_eq!(
            applied,
            vec![
                vec![0.0, 0.0],
                vec![0.0, 0.0],
                vec![1.0, 0.5],
                vec![2.0, 0.5]
            ]
        );
        // A new episode starts with nothing in flight.
        r.next_episode(&cfg);
        assert_eq!(r.delay(&[9.0, 9.0]), vec![0.0, 0.0]);
    }

    #[test]
    fn joint_noise_has_the_configured_spread() {
        let cfg = on();
        let mut r = Randomizer::new(&cfg.randomize, 9).expect("on");
        let mut sq = 0.0;
        let n = 2000;
        for _ in 0..n {
            r.draw_joint_noise(1);
            sq += r.joint_noise()[0].powi(2);
        }
        let sd = (sq / f64::from(n)).sqrt().to_degrees();
        assert!((sd - 0.1).abs() < 0.01, "sd {sd} deg");
    }
}
