//! A ring replay buffer of raw (unnormalised) transitions. Observations are normalised
//! when a batch is drawn, with the statistics of that moment (as SB3 does with
//! `VecNormalize`), so old transitions never carry stale statistics.
//!
//! With hindsight relabelling ([`ReplayBuffer::with_hindsight`]) the buffer also keeps the
//! goals of each transition and stores whole episodes: a world's transitions wait in a
//! staging list until its episode ends, then go into the ring one after the other, so
//! "a later step of the same episode" is a later slot. When a batch is drawn, each
//! transition is relabelled with probability `k / (k + 1)` (the `future` strategy): its
//! goal becomes the goal achieved at a uniformly drawn step from it to the end of its
//! episode, and the env recomputes its observations, reward and termination.
//!
//! With n-step returns ([`ReplayBuffer::with_n_step`]) each world's last `n` transitions
//! wait in a queue; a stored transition then carries the discounted sum of up to `n`
//! rewards, the observation `k <= n` steps later and the discount `gamma^(k-1)` that the
//! update's `gamma` completes to `gamma^k`. An episode's end (terminated or truncated)
//! flushes the queue with shorter horizons, so no return crosses an episode boundary.
//!
//! With teacher labels ([`ReplayBuffer::with_teacher`]) each transition also keeps the
//! action a teacher (the task's scripted reference) would have taken on its observation,
//! whoever acted; a batch carries them for the actor's imitation term (`agent.teacher_weight`).

mod file;

pub use file::{Restored, REPLAY_FORMAT};

use super::normalizer::Normalizer;
use crate::env::{Env, StepInfo, VecStep};
use crate::error::{Error, Result};
use crate::seed::Rng;
use candle_core::Tensor;
use rand::Rng as _;

/// Transitions `(obs, action, reward, next_obs, terminated)`. Truncation is not stored:
/// a time-out is bootstrapped through like any other step.
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
    /// Per slot: `gamma^(k-1)` for a `k`-step transition (1 for one step).
    discount: Vec<f32>,
    /// Per slot: the teacher's action on `obs` (`act_dim` values), where the buffer keeps
    /// teacher labels.
    teacher: Option<Vec<f32>>,
    /// Next slot to write once the buffer is full.
    pos: usize,
    // Reused host buffers for sampling (no allocation per batch).
    scratch_obs: Vec<f32>,
    scratch_next: Vec<f32>,
    scratch_act: Vec<f32>,
    scratch_rew: Vec<f32>,
    scratch_not_done: Vec<f32>,
    scratch_teacher: Vec<f32>,
    hindsight: Option<Hindsight>,
    n_step: Option<NStep>,
}

/// One transition, borrowed.
struct Transition<'a> {
    obs: &'a [f32],
    action: &'a [f32],
    reward: f32,
    next_obs: &'a [f32],
    terminated: bool,
    discount: f32,
    /// The teacher's action on `obs` (empty where the buffer keeps no labels).
    teacher: &'a [f32],
}

/// One step of one world, waiting in an n-step queue or a hindsight episode.
#[derive(Clone, Debug)]
struct Pending {
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: f32,
    next_obs: Vec<f32>,
    terminated: bool,
    teacher: Vec<f32>,
}

impl Pending {
    /// World `i`'s transition of a vectorised step (`o`, `a`: observation and action
    /// lengths), copied out.
    fn of_world(i: usize, (o, a): (usize, usize), acted: &Acted<'_>, step: &VecStep) -> Self {
        Pending {
            obs: acted.obs[i * o..(i + 1) * o].to_vec(),
            action: acted.actions[i * a..(i + 1) * a].to_vec(),
            reward: step.rewards[i],
            next_obs: step.next_obs[i * o..(i + 1) * o].to_vec(),
            terminated: step.terminated[i],
            teacher: acted.teacher_of(i, a).to_vec(),
        }
    }

    /// This step as a transition that earns `reward` and bootstraps from `next_obs`.
    fn transition<'a>(
        &'a self,
        reward: f32,
        next_obs: &'a [f32],
        terminated: bool,
        discount: f32,
    ) -> Transition<'a> {
        Transition {
            obs: &self.obs,
            action: &self.action,
            reward,
            next_obs,
            terminated,
            discount,
            teacher: &self.teacher,
        }
    }
}

/// What every world acted on in one vectorised step: `[n * obs_dim]` observations,
/// `[n * act_dim]` actions taken and, where a teacher labels them, `[n * act_dim]`
/// teacher actions.
#[derive(Clone, Copy)]
pub struct Acted<'a> {
    pub obs: &'a [f32],
    pub actions: &'a [f32],
    pub teacher: Option<&'a [f32]>,
}

impl<'a> Acted<'a> {
    /// World `i`'s teacher action (empty without labels).
    fn teacher_of(&self, i: usize, a: usize) -> &'a [f32] {
        self.teacher.map_or(&[], |t| &t[i * a..(i + 1) * a])
    }
}

/// The queues of an n-step buffer.
struct NStep {
    n: usize,
    gamma: f64,
    /// Per world: its last (up to `n`) steps, oldest first.
    queues: Vec<std::collections::VecDeque<Pending>>,
}

/// A transition's goals and flags, kept for relabelling.
#[derive(Clone, Debug)]
struct Staged {
    step: Pending,
    achieved_before: Vec<f32>,
    achieved_after: Vec<f32>,
    desired: Vec<f32>,
    info: StepInfo,
}

/// The goal storage of a hindsight buffer.
struct Hindsight {
    goal_dim: usize,
    /// Relabel a drawn transition with probability `k / (k + 1)`.
    k: usize,
    achieved_before: Vec<f32>,
    achieved_after: Vec<f32>,
    desired: Vec<f32>,
    infos: Vec<StepInfo>,
    /// Per slot: its insertion number, and one past the insertion number of the last
    /// transition of its episode.
    inserted: Vec<u64>,
    episode_end: Vec<u64>,
    /// Transitions inserted so far.
    written: u64,
    /// Per world: the transitions of its running episode.
    staging: Vec<Vec<Staged>>,
    scratch_goal: Vec<f32>,
}

/// A minibatch on the agent device.
pub struct Batch {
    /// Normalised observations `[b, obs_dim]`.
    pub obs: Tensor,
    /// Actions `[b, act_dim]`.
    pub actions: Tensor,
    /// Rewards `[b, 1]`.
    pub rewards: Tensor,
    /// Normalised next observations `[b, obs_dim]`.
    pub next_obs: Tensor,
    /// `1 - terminated`, times `gamma^(k-1)` for a `k`-step transition, `[b, 1]`: the
    /// weight of the bootstrapped value beyond the update's own `gamma`.
    pub not_done: Tensor,
    /// The teacher's actions on `obs`, `[b, act_dim]`, where the buffer keeps labels.
    pub teacher: Option<Tensor>,
}

/// Whether world `i`'s step of `step` had its physics blow up.
fn unstable(step: &VecStep, i: usize) -> bool {
    step.infos.get(i).is_some_and(|info| info.unstable)
}

impl ReplayBuffer {
    /// An empty buffer; storage grows with use up to `capacity` transitions.
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Self {
        ReplayBuffer {
            capacity: capacity.max(1),
            obs_dim,
            act_dim,
            obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            next_obs: Vec::new(),
            terminated: Vec::new(),
            discount: Vec::new(),
            teacher: None,
            pos: 0,
            scratch_obs: Vec::new(),
            scratch_next: Vec::new(),
            scratch_act: Vec::new(),
            scratch_rew: Vec::new(),
            scratch_not_done: Vec::new(),
            scratch_teacher: Vec::new(),
            hindsight: None,
            n_step: None,
        }
    }

    /// Store `n`-step transitions discounted by `gamma` (see the module docs); `n = 1` is
    /// the plain buffer. Steps enter through [`ReplayBuffer::push_step`]. Not with
    /// hindsight relabelling, whose rewards are recomputed one step at a time.
    pub fn with_n_step(mut self, n: usize, gamma: f64) -> Result<Self> {
        if n == 0 || (n > 1 && self.hindsight.is_some()) {
            return Err(Error::config(
                "agent.n_step",
                format!("{n}: must be at least 1, and 1 with hindsight relabelling (agent.her_k)"),
            ));
        }
        if n > 1 {
            self.n_step = Some(NStep {
                n,
                gamma,
                queues: Vec::new(),
            });
        }
        Ok(self)
    }

    /// Also keep a teacher's action per transition (see the module docs): every step
    /// must then come with labels ([`Acted::teacher`]), and batches carry them.
    pub fn with_teacher(mut self) -> Self {
        self.teacher = Some(Vec::new());
        self
    }

    /// Whether this buffer keeps teacher labels.
    pub fn keeps_teacher(&self) -> bool {
        self.teacher.is_some()
    }

    /// A buffer that also keeps goals (`goal_dim` values each) and relabels drawn
    /// transitions with later achieved goals of their episode with probability
    /// `k / (k + 1)` (see the module docs). Fill it with [`ReplayBuffer::push_step`]
    /// from a goal-conditioned env and draw with [`ReplayBuffer::sample_relabelled`].
    pub fn with_hindsight(
        capacity: usize,
        obs_dim: usize,
        act_dim: usize,
        goal_dim: usize,
        k: usize,
    ) -> Self {
        let mut rb = ReplayBuffer::new(capacity, obs_dim, act_dim);
        rb.hindsight = Some(Hindsight {
            goal_dim,
            k,
            achieved_before: Vec::new(),
            achieved_after: Vec::new(),
            desired: Vec::new(),
            infos: Vec::new(),
            inserted: Vec::new(),
            episode_end: Vec::new(),
            written: 0,
            staging: Vec::new(),
            scratch_goal: Vec::new(),
        });
        rb
    }

    /// Transitions waiting for their episode to end (hindsight buffers only).
    pub fn staged(&self) -> usize {
        self.hindsight
            .as_ref()
            .map_or(0, |h| h.staging.iter().map(Vec::len).sum())
    }

    pub fn len(&self) -> usize {
        self.rewards.len()
    }
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Add one transition (not to a hindsight buffer, which takes whole steps of every
    /// world through [`ReplayBuffer::push_step`]).
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
    ) -> Result<()> {
        if self.hindsight.is_some() {
            return Err(Error::InvalidArgument {
                name: "replay",
                reason: "a hindsight buffer stores whole episodes: use push_step".into(),
            });
        }
        self.insert(Transition {
            obs,
            action,
            reward,
            next_obs,
            terminated,
            discount: 1.0,
            teacher: &[],
        })
    }

    fn insert(&mut self, t: Transition<'_>) -> Result<()> {
        let Transition {
            obs,
            action,
            reward,
            next_obs,
            terminated,
            discount,
            teacher,
        } = t;
        let teacher_len = if self.teacher.is_some() {
            self.act_dim
        } else {
            0
        };
        for (what, got, expected) in [
            ("replay obs", obs.len(), self.obs_dim),
            ("replay next_obs", next_obs.len(), self.obs_dim),
            ("replay action", action.len(), self.act_dim),
            ("replay teacher action", teacher.len(), teacher_len),
        ] {
            if got != expected {
                return Err(Error::Shape {
                    context: what,
                    expected,
                    got,
                });
            }
        }
        let t = if terminated { 1.0 } else { 0.0 };
        if self.len() < self.capacity {
            self.obs.extend_from_slice(obs);
            self.actions.extend_from_slice(action);
            self.rewards.push(reward);
            self.next_obs.extend_from_slice(next_obs);
            self.terminated.push(t);
            self.discount.push(discount);
            if let Some(labels) = self.teacher.as_mut() {
                labels.extend_from_slice(teacher);
            }
        } else {
            let i = self.pos;
            let (o, a) = (self.obs_dim, self.act_dim);
            self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
            self.actions[i * a..(i + 1) * a].copy_from_slice(action);
            self.rewards[i] = reward;
            self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
            self.terminated[i] = t;
            self.discount[i] = discount;
            if let Some(labels) = self.teacher.as_mut() {
                labels[i * a..(i + 1) * a].copy_from_slice(teacher);
            }
            self.pos = (self.pos + 1) % self.capacity;
        }
        Ok(())
    }

    /// Add the transitions of one step of every world: `obs` are the observations acted
    /// on, `actions` the actions taken. The stored next observation is the true one
    /// (`step.next_obs`, the final observation where an episode ended), and only
    /// `terminated` stops bootstrapping: a truncated (timed-out) transition keeps
    /// `not_done = 1`.
    ///
    /// A world's step whose physics blew up (`info.unstable`) is not stored: its next
    /// observation is the state before the step and its reward the flat -1 of a fault,
    /// which as data would pay the agent for breaking the simulator (a -1 step beats the
    /// cost objective's ordinary ones). Its episode ends at the step before.
    pub fn push_step(&mut self, obs: &[f32], actions: &[f32], step: &VecStep) -> Result<()> {
        self.push_acted(
            Acted {
                obs,
                actions,
                teacher: None,
            },
            step,
        )
    }

    /// [`ReplayBuffer::push_step`] with the teacher's labels where `acted` has them (a
    /// buffer [`ReplayBuffer::with_teacher`] needs them).
    pub fn push_acted(&mut self, acted: Acted<'_>, step: &VecStep) -> Result<()> {
        let (o, a) = (self.obs_dim, self.act_dim);
        let n = step.rewards.len();
        let Acted { obs, actions, .. } = acted;
        if obs.len() != n * o || actions.len() != n * a || step.next_obs.len() != n * o {
            return Err(Error::Shape {
                context: "replay push_step worlds",
                expected: n,
                got: obs.len() / o.max(1),
            });
        }
        let teacher_len = acted.teacher.map_or(0, <[f32]>::len);
        let want = if self.teacher.is_some() { n * a } else { 0 };
        if teacher_len != want {
            return Err(Error::Shape {
                context: "replay push_step teacher actions",
                expected: want,
                got: teacher_len,
            });
        }
        if self.hindsight.is_some() {
            return self.stage_step(&acted, step);
        }
        if self.n_step.is_some() {
            return self.queue_step(&acted, step);
        }
        for i in (0..n).filter(|&i| !unstable(step, i)) {
            self.insert(Transition {
                obs: &obs[i * o..(i + 1) * o],
                action: &actions[i * a..(i + 1) * a],
                reward: step.rewards[i],
                next_obs: &step.next_obs[i * o..(i + 1) * o],
                terminated: step.terminated[i],
                discount: 1.0,
                teacher: acted.teacher_of(i, a),
            })?;
        }
        Ok(())
    }

    /// n-step buffers: queue each world's step; store the n-step transition of the oldest
    /// once `n` are queued, and every queued one when the episode ends.
    fn queue_step(&mut self, acted: &Acted<'_>, step: &VecStep) -> Result<()> {
        let (o, a) = (self.obs_dim, self.act_dim);
        let worlds = step.rewards.len();
        let Some(mut ns) = self.n_step.take() else {
            return Ok(());
        };
        if ns.queues.len() < worlds {
            ns.queues.resize_with(worlds, Default::default);
        }
        let mut result = Ok(());
        for i in 0..worlds {
            if !unstable(step, i) {
                ns.queues[i].push_back(Pending::of_world(i, (o, a), acted, step));
            }
            let ended = step.terminated[i] || step.truncated[i];
            while result.is_ok() && (ended || ns.queues[i].len() >= ns.n) {
                let Some(first) = ns.queues[i].front() else {
                    break;
                };
                let queue = &ns.queues[i];
                let (mut ret, mut g) = (0.0f64, 1.0f64);
                for p in queue {
                    ret += g * f64::from(p.reward);
                    g *= ns.gamma;
                }
                let last = &queue[queue.len() - 1];
                result = self.insert(first.transition(
                    ret as f32,
                    &last.next_obs,
                    last.terminated,
                    ns.gamma.powi(queue.len() as i32 - 1) as f32,
                ));
                ns.queues[i].pop_front();
            }
        }
        self.n_step = Some(ns);
        result
    }

    /// Hindsight buffers: hold each world's transition until its episode ends, then
    /// insert the whole episode.
    fn stage_step(&mut self, acted: &Acted<'_>, step: &VecStep) -> Result<()> {
        let (o, a) = (self.obs_dim, self.act_dim);
        let n = step.rewards.len();
        let g = self.hindsight.as_ref().map_or(0, |h| h.goal_dim);
        for (what, got) in [
            ("replay achieved_before", step.achieved_before.len()),
            ("replay achieved_after", step.achieved_after.len()),
            ("replay desired", step.desired.len()),
        ] {
            if got != n * g {
                return Err(Error::Shape {
                    context: what,
                    expected: n * g,
                    got,
                });
            }
        }
        let mut finished = Vec::new();
        if let Some(h) = self.hindsight.as_mut() {
            if h.staging.len() < n {
                h.staging.resize_with(n, Vec::new);
            }
            for i in 0..n {
                if unstable(step, i) {
                    // The episode ends with the step before (an empty one stores nothing).
                    finished.push(std::mem::take(&mut h.staging[i]));
                    continue;
                }
                h.staging[i].push(Staged {
                    step: Pending::of_world(i, (o, a), acted, step),
                    achieved_before: step.achieved_before[i * g..(i + 1) * g].to_vec(),
                    achieved_after: step.achieved_after[i * g..(i + 1) * g].to_vec(),
                    desired: step.desired[i * g..(i + 1) * g].to_vec(),
                    info: step.infos.get(i).copied().unwrap_or_default(),
                });
                if step.terminated[i] || step.truncated[i] {
                    finished.push(std::mem::take(&mut h.staging[i]));
                }
            }
        }
        for episode in finished {
            self.insert_episode(episode)?;
        }
        Ok(())
    }

    fn insert_episode(&mut self, episode: Vec<Staged>) -> Result<()> {
        if episode.is_empty() {
            return Ok(());
        }
        let len = episode.len() as u64;
        for t in episode {
            let p = &t.step;
            self.insert(p.transition(p.reward, &p.next_obs, p.terminated, 1.0))?;
            if let Some(h) = self.hindsight.as_mut() {
                // Only whole episodes enter a hindsight ring, so insertion w is in slot w % capacity.
                let slot = (h.written % self.capacity as u64) as usize;
                let g = h.goal_dim;
                if h.inserted.len() <= slot {
                    h.achieved_before.extend_from_slice(&t.achieved_before);
                    h.achieved_after.extend_from_slice(&t.achieved_after);
                    h.desired.extend_from_slice(&t.desired);
                    h.infos.push(t.info);
                    h.inserted.push(0);
                    h.episode_end.push(0);
                } else {
                    h.achieved_before[slot * g..(slot + 1) * g].copy_from_slice(&t.achieved_before);
                    h.achieved_after[slot * g..(slot + 1) * g].copy_from_slice(&t.achieved_after);
                    h.desired[slot * g..(slot + 1) * g].copy_from_slice(&t.desired);
                    h.infos[slot] = t.info;
                }
                h.inserted[slot] = h.written;
                h.written += 1;
            }
        }
        // Every transition of the episode now knows where the episode ends.
        if let Some(h) = self.hindsight.as_mut() {
            let end = h.written;
            let cap = self.capacity as u64;
            for k in (end - len)..end {
                h.episode_end[(k % cap) as usize] = end;
            }
        }
        Ok(())
    }

    /// Draw `batch` transitions uniformly (with replacement) and normalise them with `norm`.
    pub fn sample(&mut self, rng: &mut Rng, batch: usize, norm: &Normalizer) -> Result<Batch> {
        self.draw(rng, batch, norm, None)
    }

    /// Like [`ReplayBuffer::sample`], relabelling each drawn transition with probability
    /// `k / (k + 1)` with a goal achieved later in its episode; `env` recomputes the
    /// observations and the reward for the new goal. A plain buffer samples as
    /// [`ReplayBuffer::sample`] does.
    pub fn sample_relabelled(
        &mut self,
        rng: &mut Rng,
        batch: usize,
        norm: &Normalizer,
        env: &dyn Env,
    ) -> Result<Batch> {
        self.draw(rng, batch, norm, Some(env))
    }

    fn draw(
        &mut self,
        rng: &mut Rng,
        batch: usize,
        norm: &Normalizer,
        env: Option<&dyn Env>,
    ) -> Result<Batch> {
        let n = self.len();
        if n == 0 {
            return Err(Error::InvalidArgument {
                name: "replay",
                reason: "cannot sample from an empty buffer".into(),
            });
        }
        let (o, a) = (self.obs_dim, self.act_dim);
        self.scratch_obs.clear();
        self.scratch_next.clear();
        self.scratch_act.clear();
        self.scratch_rew.clear();
        self.scratch_not_done.clear();
        self.scratch_teacher.clear();
        for _ in 0..batch {
            let i = rng.random_range(0..n);
            if let Some(labels) = &self.teacher {
                self.scratch_teacher
                    .extend_from_slice(&labels[i * a..(i + 1) * a]);
            }
            self.scratch_obs
                .extend_from_slice(&self.obs[i * o..(i + 1) * o]);
            self.scratch_next
                .extend_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            self.scratch_act
                .extend_from_slice(&self.actions[i * a..(i + 1) * a]);
            let (mut reward, mut terminated) = (self.rewards[i], self.terminated[i] > 0.5);
            if let (Some(env), Some(h)) = (env, self.hindsight.as_mut()) {
                let relabel = h.k > 0 && rng.random_range(0..=h.k) > 0;
                if relabel && !h.infos[i].unstable {
                    let g = h.goal_dim;
                    let cap = self.capacity as u64;
                    let (from, end) = (h.inserted[i], h.episode_end[i]);
                    let future = ((from + rng.random_range(0..end - from)) % cap) as usize;
                    h.scratch_goal.clear();
                    h.scratch_goal
                        .extend_from_slice(&h.achieved_after[future * g..(future + 1) * g]);
                    let goal = &h.scratch_goal;
                    let row = self.scratch_obs.len() - o;
                    env.relabel_observation(
                        &mut self.scratch_obs[row..],
                        &h.achieved_before[i * g..(i + 1) * g],
                        goal,
                    );
                    env.relabel_observation(
                        &mut self.scratch_next[row..],
                        &h.achieved_after[i * g..(i + 1) * g],
                        goal,
                    );
                    let info = h.infos[i];
                    let (r, success) =
                        env.goal_reward(&h.achieved_after[i * g..(i + 1) * g], goal, &info);
                    // Only success depends on the goal; another terminal cause (a
                    // contact under `collision = "terminate"`) stays terminal.
                    terminated = success || (terminated && !info.success);
                    reward = r;
                }
            }
            self.scratch_rew.push(reward);
            self.scratch_not_done
                .push(if terminated { 0.0 } else { self.discount[i] });
        }
        norm.normalize_in_place(&mut self.scratch_obs);
        norm.normalize_in_place(&mut self.scratch_next);
        let dev = super::device();
        Ok(Batch {
            obs: Tensor::from_slice(&self.scratch_obs, (batch, o), &dev)?,
            actions: Tensor::from_slice(&self.scratch_act, (batch, a), &dev)?,
            rewards: Tensor::from_slice(&self.scratch_rew, (batch, 1), &dev)?,
            next_obs: Tensor::from_slice(&self.scratch_next, (batch, o), &dev)?,
            not_done: Tensor::from_slice(&self.scratch_not_done, (batch, 1), &dev)?,
            teacher: match &self.teacher {
                Some(_) => Some(Tensor::from_slice(&self.scratch_teacher, (batch, a), &dev)?),
                None => None,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ring_overwrites_the_oldest_and_keeps_terminal_flags() {
        let mut rb = ReplayBuffer::new(3, 1, 1);
        for i in 0..5 {
            let x = i as f32;
            rb.push(&[x], &[x], x, &[x + 0.5], i == 4).expect("push");
        }
        assert_eq!(rb.len(), 3);
        // Slots hold transitions 3, 4, 2 (0 and 1 overwritten).
        let mut seen = std::collections::BTreeSet::new();
        let mut rng = Rng::seed_from_u64(1);
        let norm = Normalizer::new(1, None);
        for _ in 0..20 {
            let b = rb.sample(&mut rng, 4, &norm).expect("sample");
            let r: Vec<f32> = b.rewards.flatten_all().expect("f").to_vec1().expect("v");
            let nd: Vec<f32> = b.not_done.flatten_all().expect("f").to_vec1().expect("v");
            let next: Vec<f32> = b.next_obs.flatten_all().expect("f").to_vec1().expect("v");
            for k in 0..4 {
                seen.insert(r[k] as i32);
                assert_eq!(nd[k], if r[k] == 4.0 { 0.0 } else { 1.0 });
                assert_eq!(next[k], r[k] + 0.5);
            }
        }
        assert_eq!(seen.into_iter().collect::<Vec<_>>(), vec![2, 3, 4]);
        assert!(rb.push(&[0.0, 1.0], &[0.0], 0.0, &[0.0], false).is_err());
    }

    #[test]
    fn a_step_whose_physics_blew_up_is_not_stored() {
        let blown = |mut s: VecStep| {
            s.truncated = vec![true];
            s.rewards = vec![-1.0];
            s.infos[0].unstable = true;
            s
        };
        // Plain: the good step is stored, the blown one is not.
        let mut rb = ReplayBuffer::new(10, 1, 1);
        let (obs, step) = plain_step(0.0, -3.0, false, false);
        rb.push_step(&obs, &[0.0], &step).expect("push");
        let (obs, step) = plain_step(1.0, -3.0, false, false);
        rb.push_step(&obs, &[0.0], &blown(step)).expect("push");
        assert_eq!(rb.len(), 1);
        // n-step: the queue is flushed as at an episode's end, without the blown step.
        let mut rb = ReplayBuffer::new(10, 1, 1)
            .with_n_step(3, 0.5)
            .expect("n-step");
        for x in [0.0, 1.0] {
            let (obs, step) = plain_step(x, -3.0, false, false);
            rb.push_step(&obs, &[0.0], &step).expect("push");
        }
        let (obs, step) = plain_step(2.0, -3.0, false, false);
        rb.push_step(&obs, &[0.0], &blown(step)).expect("push");
        assert_eq!(rb.len(), 2, "the two good steps, and not one more");
        let norm = Normalizer::new(1, None);
        let b = rb
            .sample(&mut Rng::seed_from_u64(0), 16, &norm)
            .expect("sample");
        let r: Vec<f32> = b.rewards.flatten_all().expect("f").to_vec1().expect("v");
        assert!(
            r.iter().all(|&r| r == -3.0 + 0.5 * -3.0 || r == -3.0),
            "{r:?}"
        );
        // Hindsight: the episode is stored up to the step before; the next one starts clean.
        let mut rb = ReplayBuffer::with_hindsight(10, 2, 1, 1, 4);
        let (obs, step) = point_step(0.0, 0.9, false);
        rb.push_step(&obs, &[1.0], &step).expect("push");
        let (obs, step) = point_step(0.1, 0.9, false);
        rb.push_step(&obs, &[1.0], &blown(step)).expect("push");
        assert_eq!((rb.len(), rb.staged()), (1, 0));
        // A world that blows up at its first step stores nothing.
        let (obs, step) = point_step(0.0, 0.9, false);
        rb.push_step(&obs, &[1.0], &blown(step)).expect("push");
        assert_eq!((rb.len(), rb.staged()), (1, 0));
    }

    /// One step of one world with a 1-D observation `x -> x + 1`.
    fn plain_step(x: f32, reward: f32, terminated: bool, truncated: bool) -> (Vec<f32>, VecStep) {
        let step = VecStep {
            obs: vec![x + 1.0],
            next_obs: vec![x + 1.0],
            rewards: vec![reward],
            terminated: vec![terminated],
            truncated: vec![truncated],
            infos: vec![StepInfo::default()],
            finished: vec![None],
            achieved_before: Vec::new(),
            achieved_after: Vec::new(),
            desired: Vec::new(),
        };
        (vec![x], step)
    }

    /// Push one world's step with the teacher label `10 * obs[0]`.
    fn push_labelled(rb: &mut ReplayBuffer, obs: &[f32], step: &VecStep) {
        let labels = [10.0 * obs[0]];
        let acted = Acted {
            obs,
            actions: &[0.0],
            teacher: Some(&labels),
        };
        rb.push_acted(acted, step).expect("push");
    }

    /// Every drawn row's first observation value beside its label.
    fn drawn_labels(rb: &mut ReplayBuffer, obs_dim: usize) -> Vec<(f32, f32)> {
        let b = rb
            .sample(
                &mut Rng::seed_from_u64(1),
                32,
                &Normalizer::new(obs_dim, None),
            )
            .expect("sample");
        let flat = |t: &Tensor| -> Vec<f32> { t.flatten_all().expect("f").to_vec1().expect("v") };
        let obs = flat(&b.obs);
        let labels = flat(
            b.teacher
                .as_ref()
                .expect("a labelled buffer's batch has labels"),
        );
        obs.chunks(obs_dim).map(|row| row[0]).zip(labels).collect()
    }

    #[test]
    fn teacher_labels_stay_with_their_transitions_in_every_kind_of_buffer() {
        // The label of the step from x is 10 x: a drawn row's label must match its obs in
        // a plain ring that wrapped, an n-step buffer and a hindsight buffer.
        let buffers = [
            ("plain", ReplayBuffer::new(4, 1, 1).with_teacher()),
            (
                "n-step",
                ReplayBuffer::new(4, 1, 1)
                    .with_n_step(2, 0.5)
                    .expect("n-step")
                    .with_teacher(),
            ),
        ];
        for (kind, mut rb) in buffers {
            for t in 0..7 {
                let (obs, step) = plain_step(t as f32, -1.0, false, t % 3 == 2);
                push_labelled(&mut rb, &obs, &step);
            }
            for (o, t) in drawn_labels(&mut rb, 1) {
                assert_eq!(t, 10.0 * o, "{kind}: the label of obs {o}");
            }
            // A step without labels is refused.
            let (obs, step) = plain_step(0.0, -1.0, false, false);
            assert!(rb.push_step(&obs, &[0.0], &step).is_err(), "{kind}");
        }
        let mut rb = ReplayBuffer::with_hindsight(10, 2, 1, 1, 4).with_teacher();
        for t in 0..3 {
            let (obs, step) = point_step(t as f32, 0.9, t == 2);
            push_labelled(&mut rb, &obs, &step);
        }
        assert_eq!(rb.len(), 3);
        for (o, t) in drawn_labels(&mut rb, 2) {
            assert_eq!(t, 10.0 * o, "hindsight: the label of obs {o}");
        }
        // A plain buffer's batch has none.
        let mut plain = ReplayBuffer::new(4, 1, 1);
        let (obs, step) = plain_step(0.0, -1.0, false, false);
        plain.push_step(&obs, &[0.0], &step).expect("push");
        let b = plain
            .sample(&mut Rng::seed_from_u64(1), 2, &Normalizer::new(1, None))
            .expect("sample");
        assert!(b.teacher.is_none());
    }

    #[test]
    fn n_step_transitions_sum_discounted_rewards_within_their_episode() {
        let mut rb = ReplayBuffer::new(100, 1, 1)
            .with_n_step(3, 0.5)
            .expect("n-step");
        // Episode 1 times out after 4 steps with rewards 1, 2, 3, 4; episode 2 is
        // terminated at its second step (rewards 10, 20).
        for (x, r, term, trunc) in [
            (0.0, 1.0, false, false),
            (1.0, 2.0, false, false),
            (2.0, 3.0, false, false),
            (3.0, 4.0, false, true),
            (10.0, 10.0, false, false),
            (11.0, 20.0, true, false),
        ] {
            let (obs, step) = plain_step(x, r, term, trunc);
            rb.push_step(&obs, &[0.0], &step).expect("push");
        }
        assert_eq!(rb.len(), 6, "every step starts one transition");
        // (obs, reward, next_obs, not_done) of each stored transition.
        let mut expected = vec![
            (0.0, 1.0 + 0.5 * 2.0 + 0.25 * 3.0, 3.0, 0.25),
            (1.0, 2.0 + 0.5 * 3.0 + 0.25 * 4.0, 4.0, 0.25),
            (2.0, 3.0 + 0.5 * 4.0, 4.0, 0.5),
            (3.0, 4.0, 4.0, 1.0),
            (10.0, 10.0 + 0.5 * 20.0, 12.0, 0.0),
            (11.0, 20.0, 12.0, 0.0),
        ];
        let mut seen = Vec::new();
        let mut rng = Rng::seed_from_u64(5);
        let norm = Normalizer::new(1, None);
        for _ in 0..20 {
            let b = rb.sample(&mut rng, 8, &norm).expect("sample");
            let col =
                |t: &Tensor| -> Vec<f32> { t.flatten_all().expect("f").to_vec1().expect("v") };
            let (o, r, n, nd) = (
                col(&b.obs),
                col(&b.rewards),
                col(&b.next_obs),
                col(&b.not_done),
            );
            for k in 0..8 {
                seen.push((o[k], r[k], n[k], nd[k]));
            }
        }
        seen.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        seen.dedup();
        expected.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        assert_eq!(seen, expected);
        // One step is the plain buffer; n-step does not combine with relabelling.
        assert!(ReplayBuffer::new(10, 1, 1).with_n_step(0, 0.9).is_err());
        assert!(ReplayBuffer::with_hindsight(10, 1, 1, 1, 4)
            .with_n_step(2, 0.9)
            .is_err());
    }

    /// One step of a single 1-D point world at `pos` moving to `pos + 0.1` towards `goal`.
    fn point_step(pos: f32, goal: f32, end: bool) -> (Vec<f32>, VecStep) {
        let next = pos + 0.1;
        let d = (next - goal).abs();
        let step = VecStep {
            obs: vec![next, goal],
            next_obs: vec![next, goal],
            rewards: vec![-d],
            terminated: vec![false],
            truncated: vec![end],
            infos: vec![StepInfo::default()],
            finished: vec![None],
            achieved_before: vec![pos],
            achieved_after: vec![next],
            desired: vec![goal],
        };
        (vec![pos, goal], step)
    }

    #[test]
    fn hindsight_buffer_stores_whole_episodes_and_relabels_with_later_achieved_goals() {
        use crate::env::point::PointReach;
        let env = PointReach::new(1, 50, Rng::seed_from_u64(0));
        let norm = Normalizer::new(2, None);
        let mut rb = ReplayBuffer::with_hindsight(100, 2, 1, 1, 1_000_000);
        // Episode 1: 0.0 -> 0.1 -> 0.2 -> 0.3 towards a goal at 0.9 (timed out).
        for (t, pos) in [0.0f32, 0.1, 0.2].into_iter().enumerate() {
            let (obs, step) = point_step(pos, 0.9, t == 2);
            assert_eq!(rb.len(), 0, "nothing is sampled before the episode ends");
            rb.push_step(&obs, &[1.0], &step).expect("push");
        }
        assert_eq!((rb.len(), rb.staged()), (3, 0));
        // Episode 2 is still running: staged, not stored.
        let (obs, step) = point_step(-0.5, -0.9, false);
        rb.push_step(&obs, &[-1.0], &step).expect("push");
        assert_eq!((rb.len(), rb.staged()), (3, 1));
        let mut rng = Rng::seed_from_u64(3);
        let mut goals_seen = std::collections::BTreeSet::new();
        for _ in 0..50 {
            let b = rb
                .sample_relabelled(&mut rng, 8, &norm, &env)
                .expect("sample");
            let o: Vec<f32> = b.obs.flatten_all().expect("f").to_vec1().expect("v");
            let n: Vec<f32> = b.next_obs.flatten_all().expect("f").to_vec1().expect("v");
            let r: Vec<f32> = b.rewards.flatten_all().expect("f").to_vec1().expect("v");
            let nd: Vec<f32> = b.not_done.flatten_all().expect("f").to_vec1().expect("v");
            for k in 0..8 {
                let (pos, goal, next) = (o[2 * k], o[2 * k + 1], n[2 * k]);
                assert_eq!(goal, n[2 * k + 1], "obs and next_obs share the new goal");
                // The goal was achieved at this step or a later one of the same episode.
                assert!(goal >= next - 1e-6 && goal <= 0.3 + 1e-6, "{pos} {goal}");
                let (reward, success) = env.goal_reward(&[next], &[goal], &StepInfo::default());
                assert_eq!(r[k], reward);
                assert_eq!(nd[k], if success { 0.0 } else { 1.0 });
                goals_seen.insert((goal * 10.0).round() as i32);
            }
        }
        assert_eq!(goals_seen.into_iter().collect::<Vec<_>>(), vec![1, 2, 3]);
        // k = 0 keeps the stored goals and rewards.
        let mut plain = ReplayBuffer::with_hindsight(100, 2, 1, 1, 0);
        let (obs, step) = point_step(0.0, 0.9, true);
        plain.push_step(&obs, &[1.0], &step).expect("push");
        let b = plain
            .sample_relabelled(&mut rng, 4, &norm, &env)
            .expect("sample");
        let o: Vec<f32> = b.obs.flatten_all().expect("f").to_vec1().expect("v");
        assert!(o.chunks(2).all(|c| c[1] == 0.9));
        // A hindsight buffer takes steps with goals only.
        let (obs, mut step) = point_step(0.0, 0.9, true);
        step.desired.clear();
        assert!(plain.push_step(&obs, &[1.0], &step).is_err());
        assert!(plain.push(&obs, &[1.0], 0.0, &obs, false).is_err());
    }
}
