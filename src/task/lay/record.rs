//! What the lay draws: the pick's bodies (robot, brick, support), the footing, and one
//! brick per slot of the wall (those not laid this episode are kept out of sight under
//! the ground, so the list of bodies does not change between episodes); the caption
//! names the brick, the phase and its error from its slot.

use super::{LayEnv, LayPhase};
use crate::task::grasp::support_visual;
use crate::task::record::brick_visual;
use crate::task::Drawn;
use crate::trajectory::{BodyVisual, Frame, Pose};
use nalgebra::Isometry3;

/// Where a brick not in the wall is drawn: well under the ground.
const HIDDEN_M: f64 = -50.0;

impl Drawn for LayEnv {
    /// Geometry of every body this env draws.
    fn visual_bodies(&self) -> Vec<BodyVisual> {
        let mut bodies = self.grasp.visual_bodies();
        let mut footing = support_visual(&self.layout.footing_boxes);
        footing.name = "footing".into();
        bodies.push(footing);
        let half = self.layout.brick_half_extents;
        let local = Pose {
            translation: [half.x as f32, half.y as f32, half.z as f32],
            rotation: [0.0, 0.0, 0.0, 1.0],
        };
        for (i, _) in self.layout.slots.iter().enumerate() {
            let mut brick = brick_visual(self.cfg.task.brick_size_mm, local);
            brick.name = format!("laid brick {i}");
            bodies.push(brick);
        }
        bodies
    }

    /// The current state as a frame (bodies in [`LayEnv::visual_bodies`] order).
    fn frame(&self, collision: bool) -> Frame {
        let mut frame = self.grasp.frame(collision);
        let world = self.grasp.world();
        frame
            .body_poses
            .push(Pose::from_isometry(&self.layout.frame));
        let laid = world.laid_brick_poses();
        let hidden = Isometry3::translation(0.0, 0.0, HIDDEN_M);
        for i in 0..self.layout.slots.len() {
            frame
                .body_poses
                .push(Pose::from_isometry(laid.get(i).unwrap_or(&hidden)));
        }
        let (d, theta) = self.errors();
        frame.target = Pose::from_isometry(&self.phase_target());
        frame.distance_mm = (d * 1000.0) as f32;
        frame.rotation_deg = theta.to_degrees() as f32;
        frame.success = self.phase == LayPhase::Done && self.episode.success;
        let (p, r) = self.placement();
        frame.note = format!(
            "BRICK {}/{}  {}  slot {:.1} mm {:.2} deg",
            self.slot + 1,
            self.layout.slots.len(),
            self.phase.name().to_uppercase(),
            p * 1000.0,
            r.to_degrees()
        );
        frame
    }
}
