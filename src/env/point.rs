//! A tiny goal-reaching task for fast agent tests: a point in `[-1, 1]^d` moves by
//! `0.1 * action` per step towards a random goal; success within 0.05.

use super::{Env, Step, StepInfo};
use crate::seed::Rng;
use rand::Rng as _;

/// Point-mass reaching in `dim` dimensions. Observation: position then goal (2*dim).
pub struct PointReach {
    dim: usize,
    pos: Vec<f32>,
    goal: Vec<f32>,
    steps: usize,
    max_steps: usize,
    rng: Rng,
}

impl PointReach {
    /// Step size per unit action.
    pub const STEP: f32 = 0.1;
    /// Success radius.
    pub const RADIUS: f32 = 0.05;

    /// Episode length limit, steps.
    pub fn max_steps(&self) -> usize {
        self.max_steps
    }

    pub fn new(dim: usize, max_steps: usize, rng: Rng) -> Self {
        PointReach {
            dim,
            pos: vec![0.0; dim],
            goal: vec![0.0; dim],
            steps: 0,
            max_steps,
            rng,
        }
    }

    fn obs(&self) -> Vec<f32> {
        self.pos.iter().chain(self.goal.iter()).copied().collect()
    }

    fn distance(&self) -> f32 {
        self.pos
            .iter()
            .zip(&self.goal)
            .map(|(p, g)| (p - g) * (p - g))
            .sum::<f32>()
            .sqrt()
    }
}

impl Env for PointReach {
    fn obs_dim(&self) -> usize {
        2 * self.dim
    }
    fn act_dim(&self) -> usize {
        self.dim
    }
    fn reset(&mut self) -> Vec<f32> {
        for i in 0..self.dim {
            self.pos[i] = self.rng.random_range(-1.0..1.0);
            self.goal[i] = self.rng.random_range(-1.0..1.0);
        }
        self.steps = 0;
        self.obs()
    }
    fn goal_dim(&self) -> usize {
        self.dim
    }
    fn achieved_goal(&self) -> Vec<f32> {
        self.pos.clone()
    }
    fn desired_goal(&self) -> Vec<f32> {
        self.goal.clone()
    }
    fn relabel_observation(&self, obs: &mut [f32], _achieved: &[f32], desired: &[f32]) {
        obs[self.dim..].copy_from_slice(desired);
    }
    fn goal_reward(&self, achieved: &[f32], desired: &[f32], _info: &StepInfo) -> (f32, bool) {
        let d = achieved
            .iter()
            .zip(desired)
            .map(|(p, g)| (p - g) * (p - g))
            .sum::<f32>()
            .sqrt();
        let success = d < Self::RADIUS;
        (-d + if success { 1.0 } else { 0.0 }, success)
    }
    fn step(&mut self, action: &[f32]) -> Step {
        for (p, a) in self.pos.iter_mut().zip(action) {
            *p = (*p + Self::STEP * a.clamp(-1.0, 1.0)).clamp(-1.0, 1.0);
        }
        self.steps += 1;
        let d = self.distance();
        let success = d < Self::RADIUS;
        Step {
            obs: self.obs(),
            reward: -d + if success { 1.0 } else { 0.0 },
            terminated: success,
            truncated: !success && self.steps >= self.max_steps,
            info: StepInfo {
                success,
                distance_mm: d * 1000.0,
                ..StepInfo::default()
            },
        }
    }
}
