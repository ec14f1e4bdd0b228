//! The grasp task's world: the reach world's arm and ground, with a *dynamic* brick
//! resting in a fixed support, fingers driven by force-limited velocity motors, and
//! friction and restitution chosen per material pair.
//!
//! **Support.** In the brick frame gravity is `(0, -sin alt, -cos alt)` for every
//! azimuth (the azimuth turns about world z), so over the study's altitudes 0..90 deg it
//! always points between the brick's -z and -y faces. The support is an L: a bottom
//! plate under the base face (z = 0) and a back wall behind the y = 0 face, so the brick
//! rests in its corner at every pose; end stops at both ends (1 mm clearance) keep it
//! from sliding lengthwise when a finger nudges it. The back wall is two pieces at the
//! brick's ends: the finger on that side passes between them. Lifting along world +z is
//! `(0, sin alt, cos alt)` in the brick frame, away from both plates, so the brick comes
//! out freely.
//!
//! **Fingers.** The URDF's prismatic finger joints (0 = open, positive = closing) are
//! velocity motors at the closing speed whose force is capped at the grip force: a
//! finger moves at the speed until the brick stops it, then pushes with the cap.
//!
//! **Materials.** Every contact involving the brick gets the pair's friction and
//! restitution from [`Materials`] through a solver-contact hook (the brick's collider
//! asks for it); pairs without the brick keep the reach world's coefficients.

use super::{to_glam_pose, World, TAG_BRICK, TAG_GROUND, TAG_ROBOT};
use crate::config::GraspConfig;
use crate::robot::Robot;
use nalgebra::{Isometry3, Vector3};
use rapier3d::prelude::*;

/// Collider tag of the support.
pub(super) const TAG_SUPPORT: u128 = 4 << 64;

/// What the fingers are told to do.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum GripperCommand {
    /// Move the fingers apart at the closing speed (to the open limit).
    #[default]
    Open,
    /// Move them together at the closing speed, pushing with at most the grip force.
    Close,
}

impl GripperCommand {
    /// What a policy's action asks of the gripper: its entry after the `dof` joint actions
    /// closes when positive; an action without one opens.
    pub fn from_action(action: &[f32], dof: usize) -> Self {
        if action.get(dof).is_some_and(|a| *a > 0.0) {
            GripperCommand::Close
        } else {
            GripperCommand::Open
        }
    }
}

/// The contact materials of the grasp world.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Material {
    Pad,
    Arm,
    Ground,
    Support,
    Brick,
    /// A laid brick or its bed (the lay task).
    Wall,
    /// The wall's footing and its bed.
    Footing,
}

/// Friction and restitution of every pair with a brick (the picked one, or a laid one), and which robot bodies are
/// finger pads. Installed as the physics hook of the grasp world.
pub(crate) struct Materials {
    finger_bodies: Vec<usize>,
    /// (friction, restitution) of the brick against pad, arm, ground, support, brick.
    pad: (f32, f32),
    arm: (f32, f32),
    ground: (f32, f32),
    support: (f32, f32),
    /// The mortar bed's (friction, restitution): laid bricks and the footing against
    /// bricks (`None` without a wall).
    pub(super) mortar: Option<(f32, f32)>,
}

impl Materials {
    fn of(&self, tag: u128) -> Option<Material> {
        match tag & !((1u128 << 64) - 1) {
            TAG_ROBOT => {
                let body = (tag & 0xFFFF) as usize;
                Some(if self.finger_bodies.contains(&body) {
                    Material::Pad
                } else {
                    Material::Arm
                })
            }
            TAG_GROUND => Some(Material::Ground),
            TAG_SUPPORT => Some(Material::Support),
            TAG_BRICK => Some(Material::Brick),
            super::wall::TAG_WALL => Some(Material::Wall),
            super::wall::TAG_FOOTING => Some(Material::Footing),
            _ => None,
        }
    }

    /// The pair's coefficients when one of them is a brick (the picked one or a laid
    /// one); `None` leaves the colliders' own.
    fn pair(&self, a: Material, b: Material) -> Option<(f32, f32)> {
        let brick = |m: Material| matches!(m, Material::Brick | Material::Wall);
        let other = match (a, b) {
            (m, o) if brick(m) => o,
            (o, m) if brick(m) => o,
            _ => return None,
        };
        match other {
            Material::Pad => Some(self.pad),
            Material::Arm => Some(self.arm),
            Material::Ground => Some(self.ground),
            Material::Support => Some(self.support),
            // Brick on brick only happens in a wall, on its beds.
            Material::Brick | Material::Wall | Material::Footing => self.mortar,
        }
    }
}

impl PhysicsHooks for Materials {
    fn modify_solver_contacts(&self, context: &mut ContactModificationContext) {
        let tag = |h: ColliderHandle| context.colliders.get(h).map_or(0, |c| c.user_data);
        let (a, b) = (
            self.of(tag(context.collider1)),
            self.of(tag(context.collider2)),
        );
        let (Some(a), Some(b)) = (a, b) else {
            return;
        };
        if let (Some((mu, e)), Some(rigid)) = (self.pair(a, b), context.rigid_mut()) {
            *rigid.friction = mu;
            *rigid.restitution = e;
        }
    }
}

/// A box of the support in the brick frame: centre and half extents, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SupportBox {
    pub centre: Vector3<f64>,
    pub half_extents: Vector3<f64>,
}

impl SupportBox {
    /// The box spanning `x`, `y` and `z`, each a `(low, high)` range, m.
    pub fn spanning(x: (f64, f64), y: (f64, f64), z: (f64, f64)) -> Self {
        let span = |(lo, hi): (f64, f64)| ((lo + hi) / 2.0, (hi - lo) / 2.0);
        let ((cx, hx), (cy, hy), (cz, hz)) = (span(x), span(y), span(z));
        SupportBox {
            centre: Vector3::new(cx, cy, cz),
            half_extents: Vector3::new(hx, hy, hz),
        }
    }
}

/// Insert a fixed body at `pose` made of `boxes` (in its frame), their colliders with
/// `friction` and the tag `tag`: the support, the wall's footing.
pub(super) fn insert_fixed_boxes(
    physics: &mut PhysicsWorld,
    pose: &Isometry3<f64>,
    boxes: &[SupportBox],
    friction: f32,
    tag: u128,
) -> RigidBodyHandle {
    let body = physics.insert_body(RigidBodyBuilder::fixed().pose(to_glam_pose(pose)).build());
    for b in boxes {
        let (h, c) = (b.half_extents, b.centre);
        let collider = ColliderBuilder::cuboid(h.x as f32, h.y as f32, h.z as f32)
            .translation(Vector::new(c.x as f32, c.y as f32, c.z as f32))
            .friction(friction)
            .user_data(tag)
            .build();
        physics.insert_collider(collider, Some(body));
    }
    body
}

/// The parts only the grasp world has.
pub(crate) struct GraspParts {
    pub(crate) materials: Materials,
    support: RigidBodyHandle,
    support_boxes: Vec<SupportBox>,
    /// Indices (into the robot's joints) of the finger joints.
    fingers: Vec<usize>,
    grip_force: f32,
    speed: f32,
    stroke: f32,
    finger_damping: f32,
    /// Force shift per metre of finger asymmetry, N/m.
    sync_stiffness: f32,
    command: GripperCommand,
    brick_collider: ColliderHandle,
    brick_half_extents: Vector3<f64>,
}

/// The fingers' contact with the brick right now.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GraspContacts {
    /// Normal force of each finger on the brick, N (in the robot's finger order).
    pub pad_force_n: [f64; 2],
    /// Deepest penetration of a finger into the brick, m (0 without contact).
    pub pad_penetration_m: f64,
    /// A robot body other than a finger touches the brick or the support.
    pub arm_contact: bool,
    /// A finger touches the support.
    pub finger_support_contact: bool,
}

impl GraspContacts {
    /// Both fingers push with at least `force` N.
    pub fn both_pads_at_least(&self, force: f64) -> bool {
        self.pad_force_n.iter().all(|f| *f >= force)
    }
}

/// The support's boxes in the brick frame for a brick of half extents `half` (m).
pub fn support_boxes(cfg: &GraspConfig, half: Vector3<f64>) -> Vec<SupportBox> {
    let t = cfg.support_thickness_mm / 1000.0;
    let c = cfg.support_stop_clearance_mm / 1000.0;
    let wall = (cfg.support_wall_length_mm / 1000.0).min(half.x);
    let stop_h = cfg.support_stop_height_mm / 1000.0;
    let (lx, ly, lz) = (2.0 * half.x, 2.0 * half.y, 2.0 * half.z);
    let make = SupportBox::spanning;
    vec![
        // Bottom plate under the base face, out to the stops.
        make((-c - t, lx + c + t), (-t, ly), (-t, 0.0)),
        // Back wall behind the y = 0 face: two pieces at the ends.
        make((-c - t, wall), (-t, 0.0), (0.0, lz)),
        make((lx - wall, lx + c + t), (-t, 0.0), (0.0, lz)),
        // End stops.
        make((-c - t, -c), (0.0, ly), (0.0, stop_h)),
        make((lx + c, lx + c + t), (0.0, ly), (0.0, stop_h)),
    ]
}

impl World {
    /// The grasp task's parts: the support fixed at `brick_pose`, the dynamic brick (half
    /// extents `brick_half_extents`, m) resting in it with its base corner at `brick_pose`,
    /// stiffer contacts, the materials and the finger motors; the fingers open.
    pub(super) fn insert_grasp_parts(
        &mut self,
        robot: &Robot,
        grasp: &GraspConfig,
        brick_pose: &Isometry3<f64>,
        brick_half_extents: [f32; 3],
    ) {
        let fingers = robot.finger_joints();
        let finger_bodies = fingers.iter().map(|&j| robot.joints[j].child).collect();
        let physics = &mut self.physics;
        // Stiffer contacts than Rapier's default (30 Hz) keep a 100 N grip from sinking
        // millimetres into the brick.
        let freq = grasp.contact_frequency_hz as f32;
        physics
            .integration_parameters
            .contact_softness
            .natural_frequency = freq;
        physics
            .integration_parameters
            .static_contact_softness
            .natural_frequency = 2.0 * freq;
        // Friction in the position-correction pass too: without it a brick squeezed
        // between two pads creeps along them at about 1 mm/s (measured).
        physics.integration_parameters.friction_in_bias_pass = true;

        let half = Vector3::new(
            f64::from(brick_half_extents[0]),
            f64::from(brick_half_extents[1]),
            f64::from(brick_half_extents[2]),
        );
        let boxes = support_boxes(grasp, half);
        let support = insert_fixed_boxes(physics, brick_pose, &boxes, 0.8, TAG_SUPPORT);

        let [hx, hy, hz] = brick_half_extents;
        let brick = physics.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(to_glam_pose(brick_pose))
                .ccd_enabled(true)
                .can_sleep(false)
                .build(),
        );
        let brick_collider = ColliderBuilder::cuboid(hx, hy, hz)
            .translation(Vector::new(hx, hy, hz))
            .density(grasp.brick_density_kg_m3 as f32)
            .friction(grasp.support_brick_friction as f32)
            .active_hooks(ActiveHooks::MODIFY_SOLVER_CONTACTS)
            .user_data(TAG_BRICK)
            .build();
        let brick_collider = physics.insert_collider(brick_collider, Some(brick));
        self.brick = brick;
        let pair = |f: f64, e: f64| (f as f32, e as f32);
        self.grasp = Some(GraspParts {
            materials: Materials {
                finger_bodies,
                pad: pair(grasp.pad_brick_friction, grasp.pad_brick_restitution),
                arm: pair(grasp.arm_brick_friction, grasp.arm_brick_restitution),
                ground: pair(grasp.ground_brick_friction, grasp.ground_brick_restitution),
                support: pair(
                    grasp.support_brick_friction,
                    grasp.support_brick_restitution,
                ),
                mortar: None,
            },
            support,
            support_boxes: boxes,
            fingers,
            grip_force: grasp.grip_force_n as f32,
            speed: (grasp.closing_speed_mm_s / 1000.0) as f32,
            stroke: (grasp.stroke_mm / 1000.0) as f32,
            finger_damping: grasp.finger_motor_damping as f32,
            sync_stiffness: (grasp.finger_sync_n_per_mm * 1000.0) as f32,
            command: GripperCommand::Open,
            brick_collider,
            brick_half_extents: half,
        });
        self.apply_gripper_command();
    }

    /// Whether this is a grasp world (dynamic brick, gripping fingers).
    pub fn is_grasp_world(&self) -> bool {
        self.grasp.is_some()
    }

    /// Tell the fingers to open or close (a no-op in the reach world).
    pub fn set_gripper(&mut self, command: GripperCommand) {
        let changed = self.grasp.as_mut().is_some_and(|g| {
            let changed = g.command != command;
            g.command = command;
            changed
        });
        if changed {
            self.apply_gripper_command();
        }
    }

    /// The current gripper command.
    pub fn gripper_command(&self) -> GripperCommand {
        self.grasp
            .as_ref()
            .map_or(GripperCommand::Open, |g| g.command)
    }

    /// Change the grip force cap, N (tests and studies of slip).
    pub fn set_grip_force(&mut self, force_n: f64) {
        if let Some(g) = self.grasp.as_mut() {
            g.grip_force = force_n as f32;
        }
        self.apply_gripper_command();
    }

    /// The configured grip force cap, N (0 in the reach world).
    pub fn grip_force(&self) -> f64 {
        self.grasp.as_ref().map_or(0.0, |g| f64::from(g.grip_force))
    }

    /// The fingers of a parallel gripper move together (one drive, a rack or a belt):
    /// here each has its own force-capped motor, and the caps are shifted against any
    /// asymmetry, `F -/+ k (q_i - q_mean)`, so a gripped brick cannot drift freely
    /// between two saturated fingers. A no-op outside a closing grasp world.
    pub(super) fn synchronise_fingers(&mut self) {
        let Some(g) = self.grasp.as_ref() else {
            return;
        };
        if g.command != GripperCommand::Close || g.fingers.len() != 2 || g.sync_stiffness <= 0.0 {
            return;
        }
        let q = self.finger_positions();
        let mean = (q[0] + q[1]) / 2.0;
        let f = f64::from(g.grip_force);
        let k = f64::from(g.sync_stiffness);
        let caps: Vec<f32> = q
            .iter()
            .map(|qi| (f - k * (qi - mean)).clamp(0.0, 2.0 * f) as f32)
            .collect();
        let joints: Vec<MultibodyJointHandle> = g.fingers.iter().map(|&j| self.joints[j]).collect();
        for (h, cap) in joints.iter().zip(caps) {
            if let Some((mb, link)) = self.physics.multibody_joints.get_mut(*h) {
                if let Some(l) = mb.link_mut(link) {
                    l.joint.data.set_motor_max_force(JointAxis::LinX, cap);
                }
            }
        }
    }

    fn apply_gripper_command(&mut self) {
        let Some(g) = self.grasp.as_ref() else {
            return;
        };
        let velocity = match g.command {
            GripperCommand::Open => -g.speed,
            GripperCommand::Close => g.speed,
        };
        for &j in &g.fingers {
            if let Some((mb, link)) = self.physics.multibody_joints.get_mut(self.joints[j]) {
                if let Some(l) = mb.link_mut(link) {
                    l.joint
                        .data
                        .set_motor_model(JointAxis::LinX, MotorModel::ForceBased)
                        .set_motor(JointAxis::LinX, 0.0, velocity, 0.0, g.finger_damping)
                        .set_motor_max_force(JointAxis::LinX, g.grip_force)
                        .set_limits(JointAxis::LinX, [0.0, g.stroke]);
                }
            }
        }
    }

    /// How far each finger has closed from fully open, m (robot finger order).
    pub fn finger_positions(&self) -> Vec<f64> {
        let Some(g) = self.grasp.as_ref() else {
            return Vec::new();
        };
        // A prismatic finger along its x axis: coordinate 0.
        g.fingers
            .iter()
            .map(|&j| self.joint_coordinate(j, 0))
            .collect()
    }

    /// The finger stroke, m (0 in the reach world).
    pub fn finger_stroke(&self) -> f64 {
        self.grasp.as_ref().map_or(0.0, |g| f64::from(g.stroke))
    }

    /// The fingers' contact with the brick, and contacts that should not happen.
    pub fn grasp_contacts(&self) -> GraspContacts {
        let mut out = GraspContacts::default();
        let Some(g) = self.grasp.as_ref() else {
            return out;
        };
        let dt = self.physics.integration_parameters.dt;
        let tag = |h: ColliderHandle| self.physics.colliders.get(h).map_or(0, |c| c.user_data);
        let kind = |t: u128| t & !((1u128 << 64) - 1);
        for pair in self.physics.narrow_phase.contact_pairs() {
            // Touching, not a speculative contact within the prediction distance.
            if pair.total_impulse_magnitude() <= 0.0 {
                continue;
            }
            let (a, b) = (tag(pair.collider1), tag(pair.collider2));
            let robot_tag = match (kind(a), kind(b)) {
                (TAG_ROBOT, TAG_BRICK | TAG_SUPPORT) => a,
                (TAG_BRICK | TAG_SUPPORT, TAG_ROBOT) => b,
                _ => continue,
            };
            let with_brick =
                pair.collider1 == g.brick_collider || pair.collider2 == g.brick_collider;
            let body = (robot_tag & 0xFFFF) as usize;
            let finger = g.materials.finger_bodies.iter().position(|&f| f == body);
            match (finger, with_brick) {
                (Some(i), true) => {
                    if let Some(f) = out.pad_force_n.get_mut(i) {
                        *f += f64::from(pair.total_impulse_magnitude() / dt);
                    }
                    for m in pair.manifolds() {
                        for p in &m.points {
                            out.pad_penetration_m = out.pad_penetration_m.max(f64::from(-p.dist));
                        }
                    }
                }
                (Some(_), false) => out.finger_support_contact = true,
                (None, _) => out.arm_contact = true,
            }
        }
        out
    }

    /// The brick's centre, world frame, m.
    pub fn brick_centre(&self) -> Vector3<f64> {
        let half = self
            .grasp
            .as_ref()
            .map_or(Vector3::zeros(), |g| g.brick_half_extents);
        (self.brick_pose() * nalgebra::Point3::from(half)).coords
    }

    /// The brick's linear velocity, m/s.
    pub fn brick_velocity(&self) -> Vector3<f64> {
        self.physics
            .bodies
            .get(self.brick)
            .map_or(Vector3::zeros(), |b| {
                let v = b.linvel();
                Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
            })
    }

    /// The brick's mass, kg (0 for the reach world's fixed brick).
    pub fn brick_mass(&self) -> f64 {
        self.physics
            .bodies
            .get(self.brick)
            .filter(|b| b.is_dynamic())
            .map_or(0.0, |b| f64::from(b.mass()))
    }

    /// The support's pose and its boxes in that frame (empty in the reach world).
    pub fn support(&self) -> (Isometry3<f64>, Vec<SupportBox>) {
        match self.grasp.as_ref() {
            None => (Isometry3::identity(), Vec::new()),
            Some(g) => (self.pose_of(g.support), g.support_boxes.clone()),
        }
    }
}
