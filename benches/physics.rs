//! Criterion benches of the workcell: one physics step, one control step of one world,
//! and one control step of a VecEnv of 8 worlds.

use brickgrasp::config::Config;
use brickgrasp::env::{Env, VecEnv};
use brickgrasp::robot::Robot;
use brickgrasp::task::ReachEnv;
use criterion::{criterion_group, criterion_main, Criterion};
use std::sync::Arc;

fn physics_step(c: &mut Criterion) {
    let cfg = Config::default();
    let robot = Robot::load_default().expect("robot");
    let mut world = brickgrasp::bench::sweep_world(&robot, &cfg).expect("world");
    let limits = robot.arm_limits();
    let mut target = cfg.task.initial_joints_rad();
    let mut k = 0usize;
    c.bench_function("physics_step_one_world", |b| {
        b.iter(|| {
            brickgrasp::bench::sweep_targets(&mut target, &limits, k);
            k += 1;
            world.step(&target, 1)
        })
    });
}

fn env_steps(c: &mut Criterion) {
    let cfg = Config::default();
    let robot = Arc::new(Robot::load_default().expect("robot"));
    let mut env = ReachEnv::new(robot.clone(), &cfg, 1).expect("env");
    env.reset();
    let action = [0.3f32, -0.2, 0.1, 0.5, -0.4, 0.2];
    c.bench_function("env_step_one_world", |b| {
        b.iter(|| {
            let s = env.step(&action);
            if s.terminated || s.truncated {
                env.reset();
            }
        })
    });
    let envs = (0..8)
        .map(|i| ReachEnv::new(robot.clone(), &cfg, i).expect("env"))
        .collect();
    let mut v = VecEnv::new(envs, 0).expect("vec env");
    v.reset();
    let actions: Vec<f32> = (0..48)
        .map(|j| ((j * 37 % 19) as f32 / 9.5 - 1.0) * 0.5)
        .collect();
    c.bench_function("vec_env_step_8_worlds", |b| {
        b.iter(|| v.step(&actions).expect("step"))
    });
}

criterion_group!(benches, physics_step, env_steps);
criterion_main!(benches);
