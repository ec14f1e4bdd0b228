//! What the pick draws: the robot, the brick and its support, the phase target as the
//! target triad, and the phase and grip force in the caption.

use super::{GraspEnv, Phase};
use crate::task::Drawn;
use crate::trajectory::{BodyKind, BodyVisual, Frame, Geometry, Pose, VisualShape};

/// Support colour (linear RGB): blued steel.
const SUPPORT_COLOR: [f32; 3] = [0.18, 0.22, 0.3];

/// The support as a body: its boxes (in the brick frame) in blued steel.
pub fn support_visual(boxes: &[crate::sim::SupportBox]) -> BodyVisual {
    BodyVisual {
        name: "support".into(),
        kind: BodyKind::Base,
        shapes: boxes
            .iter()
            .map(|b| VisualShape {
                local: Pose {
                    translation: [b.centre.x as f32, b.centre.y as f32, b.centre.z as f32],
                    rotation: [0.0, 0.0, 0.0, 1.0],
                },
                geometry: Geometry::Box {
                    half_extents: [
                        b.half_extents.x as f32,
                        b.half_extents.y as f32,
                        b.half_extents.z as f32,
                    ],
                },
                color: SUPPORT_COLOR,
            })
            .collect(),
    }
}

impl Drawn for GraspEnv {
    /// Geometry of every body this env draws: the robot's, the brick, the support.
    fn visual_bodies(&self) -> Vec<BodyVisual> {
        let mut bodies = self.reach.visual_bodies();
        let (_, boxes) = self.reach.world().support();
        bodies.push(support_visual(&boxes));
        bodies
    }

    /// The current state as a frame (bodies in [`GraspEnv::visual_bodies`] order).
    fn frame(&self, collision: bool) -> Frame {
        let mut frame = self.reach.frame(collision);
        frame
            .body_poses
            .push(Pose::from_isometry(&self.reach.world().support().0));
        let (d, theta) = self.errors();
        frame.target = Pose::from_isometry(&self.phase_target());
        frame.distance_mm = (d * 1000.0) as f32;
        frame.rotation_deg = theta.to_degrees() as f32;
        frame.success = self.phase == Phase::Done && self.episode.success;
        frame.note = format!(
            "{}  grip {:3.0} N",
            self.phase.name().to_uppercase(),
            self.grip_force()
        );
        frame
    }
}
