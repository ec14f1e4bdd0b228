//! brickgrasp: a KUKA KR 50 R2500 with a parallel gripper learns, by Soft Actor-Critic,
//! to reach the grasp pose of a brick lying at a complex pose.
//!
//! Layers, each usable alone: [`robot`] (URDF, kinematics), [`sim`] (the Rapier world),
//! [`task`] (the study's reach task), [`env`] (vectorised worlds), [`policy`] (the
//! controller interface), [`trajectory`] (what the renderer draws).

pub mod agent;
pub mod config;
pub mod env;
pub mod error;
pub mod policy;
pub mod render;
pub mod report;
pub mod seed;
pub mod trajectory;

pub use error::{Error, Result};
pub mod bench;
pub mod civil_time;
pub mod distribution;
pub mod eval;
pub mod experiment;
pub mod fault;
pub mod fsutil;
pub mod onnx;
pub mod perception;
/// The Python extension (`brickgrasp._brickgrasp`), built by maturin with `--features python`.
#[cfg(feature = "python")]
mod python;
pub mod robot;
pub mod run_dir;
pub mod sim;
pub mod task;
pub mod tensorboard;
pub mod train;
pub mod version;
