//! One Rapier world: the robot as a multibody of motor-driven joints on a fixed base,
//! a ground plane and the brick held at its reported pose.
//!
//! The world is driven by joint *targets*: [`World::step`] moves each position motor's
//! target linearly from the previous command to the new one over the control period,
//! so the motors see a ramp, never a jump (big jumps make thin geometry tunnel).

use crate::config::SimConfig;
use crate::error::{Error, Result};
use crate::robot::{JointKind, Mimic, Robot};
use crate::trajectory::Geometry;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

/// Collider user-data tags (the low bits carry the robot body index).
const TAG_ROBOT: u128 = 1 << 64;
const TAG_GROUND: u128 = 2 << 64;
const TAG_BRICK: u128 = 3 << 64;

/// What happened during one control step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ContactReport {
    /// A robot collider touched the ground.
    pub ground: bool,
    /// A robot collider touched the brick.
    pub brick: bool,
    /// Two non-adjacent robot bodies touched.
    pub self_collision: bool,
}

impl ContactReport {
    /// Any contact at all.
    pub fn any(&self) -> bool {
        self.ground || self.brick || self.self_collision
    }
}

/// The outcome of [`World::step`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepReport {
    pub contacts: ContactReport,
    /// A body's pose became non-finite or its speed exceeded `max_link_speed`.
    pub unstable: bool,
}

pub(crate) fn to_glam_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

pub(crate) fn from_glam_pose(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z)),
        UnitQuaternion::from_quaternion(Quaternion::new(
            f64::from(r.w),
            f64::from(r.x),
            f64::from(r.y),
            f64::from(r.z),
        )),
    )
}

fn shape_collider(g: &Geometry) -> ColliderBuilder {
    match *g {
        Geometry::Box {
            half_extents: [x, y, z],
        } => ColliderBuilder::cuboid(x, y, z),
        // Rapier's cylinder and capsule run along local y; URDF's along z.
        Geometry::Cylinder {
            radius,
            half_length,
        } => ColliderBuilder::cylinder(half_length, radius),
        Geometry::Capsule {
            radius,
            half_length,
        } => ColliderBuilder::capsule_z(half_length, radius),
        Geometry::Sphere { radius } => ColliderBuilder::ball(radius),
        // The robot loader hands over convex pieces; their hull is themselves.
        Geometry::Mesh { ref mesh } => {
            let points: Vec<Vector> = mesh
                .vertices
                .iter()
                .map(|v| Vector::new(v[0], v[1], v[2]))
                .collect();
            ColliderBuilder::convex_mesh(points.clone(), &mesh.triangles)
                .or_else(|| ColliderBuilder::convex_hull(&points))
                .unwrap_or_else(|| ColliderBuilder::ball(1e-3))
        }
    }
}

/// Drops contacts between the robot body pairs listed in `robot.ignore_collision_pairs`.
struct IgnoredPairs(Vec<(usize, usize)>);

impl PhysicsHooks for IgnoredPairs {
    fn filter_contact_pair(&self, context: &PairFilterContext) -> Option<SolverFlags> {
        let tag = |h: ColliderHandle| context.colliders.get(h).map_or(0, |c| c.user_data);
        let (a, b) = (tag(context.collider1), tag(context.collider2));
        let robot = |t: u128| t & !((1u128 << 64) - 1) == TAG_ROBOT;
        if robot(a) && robot(b) {
            let (i, k) = ((a & 0xFFFF) as usize, (b & 0xFFFF) as usize);
            if self.0.contains(&(i.min(k), i.max(k))) {
                return None;
            }
        }
        Some(SolverFlags::COMPUTE_RIGID_IMPULSES)
    }
}

/// The hooks a world steps with: the ignored robot pairs (mesh arms) and the grasp
/// world's per-pair materials, either or both.
struct WorldHooks<'a> {
    ignored: Option<&'a IgnoredPairs>,
    materials: Option<&'a grasp::Materials>,
}

impl PhysicsHooks for WorldHooks<'_> {
    fn filter_contact_pair(&self, context: &PairFilterContext) -> Option<SolverFlags> {
        match self.ignored {
            Some(ignored) => ignored.filter_contact_pair(context),
            None => Some(SolverFlags::COMPUTE_RIGID_IMPULSES),
        }
    }

    fn modify_solver_contacts(&self, context: &mut ContactModificationContext) {
        if let Some(materials) = self.materials {
            materials.modify_solver_contacts(context);
        }
    }
}

fn shape_frame(g: &Geometry) -> Isometry3<f64> {
    match g {
        Geometry::Cylinder { .. } => {
            Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2)
        }
        _ => Isometry3::identity(),
    }
}

/// A rotation whose x axis is `axis` (rapier's revolute joints turn about local x).
fn frame_with_x_along(axis: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), axis).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    })
}

/// The simulated workcell.
pub struct World {
    physics: PhysicsWorld,
    bodies: Vec<RigidBodyHandle>,
    /// Multibody handle per robot joint.
    joints: Vec<MultibodyJointHandle>,
    arm_joints: Vec<usize>,
    brick: RigidBodyHandle,
    /// Current motor targets of the arm joints, rad.
    targets: Vec<f64>,
    /// Gains of the position motors.
    stiffness: f32,
    damping: f32,
    max_link_speed: f32,
    /// Pairs of robot bodies joined by a joint or listed as ignored (never reported as
    /// self-collision).
    adjacent: Vec<(usize, usize)>,
    /// Contact filter for the ignored pairs; `None` (the plain step) when there are none.
    hooks: Option<IgnoredPairs>,
    /// The grasp task's dynamic brick, support, materials and finger motors (`None` in
    /// the reach task's world, whose brick is fixed).
    grasp: Option<grasp::GraspParts>,
    /// The lay task's footing and laid bricks (`None` without a wall).
    wall: Option<wall::WallParts>,
    /// The joints that follow another (URDF `<mimic>`), whose motors track their leader.
    followers: Vec<Follower>,
}

/// A joint that follows another ([`Mimic`]), as its motor sees it.
struct Follower {
    /// Index of the joint (robot joint order), its rule, its limits and its motor's axis.
    index: usize,
    mimic: Mimic,
    lower: f64,
    upper: f64,
    axis: JointAxis,
    /// The leader's position among the arm joints: it follows the leader's ramped
    /// target, as the leader's own motor does. `None`: it follows where the leader is.
    leader_on_arm: Option<usize>,
    /// The leader's generalised coordinate (3 for a revolute joint, 0 for a prismatic one).
    leader_coordinate: usize,
}

/// Point the position motor of joint `handle` on `axis` at `target` (rad or m), with
/// `gains` (stiffness, damping).
fn set_motor_position(
    physics: &mut PhysicsWorld,
    handle: MultibodyJointHandle,
    axis: JointAxis,
    target: f64,
    (stiffness, damping): (f32, f32),
) {
    if let Some((mb, link)) = physics.multibody_joints.get_mut(handle) {
        if let Some(l) = mb.link_mut(link) {
            l.joint
                .data
                .set_motor_position(axis, target as f32, stiffness, damping);
        }
    }
}

/// The generalised coordinate of a joint of `kind` (a revolute joint's angle comes after
/// x, y, z) and the motor axis that drives it.
fn free_axis(kind: JointKind) -> (usize, JointAxis) {
    match kind {
        JointKind::Revolute => (3, JointAxis::AngX),
        JointKind::Prismatic => (0, JointAxis::LinX),
    }
}

/// Insert the robot's bodies with their colliders, each at its pose for the joint
/// `values` (so the multibody starts consistent); the base is fixed.
fn insert_arm_bodies(
    physics: &mut PhysicsWorld,
    robot: &Robot,
    values: &[f64],
) -> Vec<RigidBodyHandle> {
    let poses = robot.body_isometries_all(values);
    let mut bodies = Vec::with_capacity(robot.bodies.len());
    for (i, (body, pose)) in robot.bodies.iter().zip(&poses).enumerate() {
        let builder = if i == 0 {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::dynamic()
        };
        let com = body.com;
        let mprops = MassProperties::with_inertia_matrix(
            Vector::new(com.x as f32, com.y as f32, com.z as f32),
            body.mass.max(1e-3) as f32,
            Mat3::from_cols_array(
                &body
                    .inertia
                    .transpose()
                    .as_slice()
                    .iter()
                    .map(|v| *v as f32)
                    .collect::<Vec<_>>()
                    .try_into()
                    .unwrap_or([0.0; 9]),
            ),
        );
        let rb = builder
            .pose(to_glam_pose(pose))
            .additional_mass_properties(mprops)
            // Motors do not wake sleeping bodies: keep the arm awake.
            .can_sleep(false)
            .build();
        let h = physics.insert_body(rb);
        for shape in &body.shapes {
            let local = shape.local * shape_frame(&shape.geometry);
            let mut collider = shape_collider(&shape.geometry)
                .position(to_glam_pose(&local))
                .density(0.0)
                .friction(0.8)
                .user_data(TAG_ROBOT | i as u128);
            if !robot.ignored_pairs.is_empty() {
                collider = collider.active_hooks(ActiveHooks::FILTER_CONTACT_PAIRS);
            }
            let collider = collider.build();
            physics.insert_collider(collider, Some(h));
        }
        bodies.push(h);
    }
    bodies
}

/// Join `bodies` by the robot's joints as one multibody, each joint's position motor
/// (with `gains`) aimed at its value in `values`.
fn insert_arm_joints(
    physics: &mut PhysicsWorld,
    robot: &Robot,
    bodies: &[RigidBodyHandle],
    values: &[f64],
    (stiffness, damping): (f32, f32),
) -> Result<Vec<MultibodyJointHandle>> {
    let mut joints = Vec::with_capacity(robot.joints.len());
    for (j, joint) in robot.joints.iter().enumerate() {
        let frame_rot = frame_with_x_along(&joint.axis.into_inner());
        let frame1 = joint.origin * Isometry3::from_parts(Translation3::identity(), frame_rot);
        let frame2 = Isometry3::from_parts(Translation3::identity(), frame_rot);
        let (axes, axis) = match joint.kind {
            JointKind::Revolute => (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX),
            JointKind::Prismatic => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
        };
        let target = values[j];
        let mut builder = GenericJointBuilder::new(axes)
            .local_frame1(to_glam_pose(&frame1))
            .local_frame2(to_glam_pose(&frame2))
            .contacts_enabled(false)
            .motor_position(axis, target as f32, stiffness, damping);
        if joint.lower.is_finite() && joint.upper.is_finite() {
            builder = builder.limits(axis, [joint.lower as f32, joint.upper as f32]);
        }
        let handle = physics
            .insert_multibody_joint(bodies[joint.parent], bodies[joint.child], builder.build())
            .ok_or_else(|| Error::Urdf {
                element: format!("joint `{}`", joint.name),
                reason: "could not be added to the multibody (loop?)".into(),
            })?;
        joints.push(handle);
    }
    Ok(joints)
}

/// Move the multibody's joints to `values`: generalised coordinates start at zero, so
/// the arm joints are displaced to q0 and the followers to their leaders' values.
fn displace_arm_joints(
    physics: &mut PhysicsWorld,
    robot: &Robot,
    joints: &[MultibodyJointHandle],
    values: &[f64],
) {
    let displaced = |(j, value): &(usize, &f64)| robot.arm_joints.contains(j) || **value != 0.0;
    for (j, &value) in values.iter().enumerate().filter(displaced) {
        if let Some((mb, link)) = physics.multibody_joints.get_mut(joints[j]) {
            if let Some(l) = mb.link_mut(link) {
                l.joint.apply_displacement(&[value as f32]);
            }
        }
    }
}

/// The robot's `<mimic>` joints whose motors track their leader (those in `driven`
/// excluded: another drive moves them).
fn followers(robot: &Robot, driven: &[usize]) -> Vec<Follower> {
    (robot.joints.iter().enumerate())
        .filter(|(index, _)| !driven.contains(index))
        .filter_map(|(index, joint)| {
            let mimic = joint.mimic?;
            Some(Follower {
                index,
                mimic,
                lower: joint.lower,
                upper: joint.upper,
                axis: free_axis(joint.kind).1,
                leader_on_arm: robot.arm_joints.iter().position(|&a| a == mimic.leader),
                leader_coordinate: free_axis(robot.joints.get(mimic.leader)?.kind).0,
            })
        })
        .collect()
}

impl World {
    /// Build the world: the arm at `q0` (rad, held there), the ground, and the brick (a
    /// box of `brick_half_extents`, m) with its base corner frame at `brick_pose`. Without
    /// `grasp` the brick is fixed (the reach task); with it the brick is dynamic, resting
    /// in a support fixed at `brick_pose`, and the fingers grip (see [`grasp`]).
    pub fn new(
        robot: &Robot,
        sim: &SimConfig,
        q0: &[f64],
        brick_pose: &Isometry3<f64>,
        brick_half_extents: [f32; 3],
        grasp: Option<&crate::config::GraspConfig>,
    ) -> Result<Self> {
        // The grasp world drives the fingers itself: they start open and follow no one.
        let driven = if grasp.is_some() {
            robot.finger_joints()
        } else {
            Vec::new()
        };
        let mut world = Self::arm(robot, sim, q0, &driven)?;
        let ground = ColliderBuilder::halfspace(nalgebra::Unit::new_unchecked(Vector::Z))
            .friction(0.8)
            .user_data(TAG_GROUND)
            .build();
        world.physics.insert_collider(ground, None);
        match grasp {
            Some(grasp) => world.insert_grasp_parts(robot, grasp, brick_pose, brick_half_extents),
            None => world.insert_fixed_brick(brick_pose, brick_half_extents),
        }
        Ok(world)
    }

    /// The reach task's brick: fixed, its base corner frame at `pose`.
    fn insert_fixed_brick(&mut self, pose: &Isometry3<f64>, [hx, hy, hz]: [f32; 3]) {
        // The brick frame is its base corner; the box centre sits half a size away.
        let brick = self
            .physics
            .insert_body(RigidBodyBuilder::fixed().pose(to_glam_pose(pose)).build());
        let brick_collider = ColliderBuilder::cuboid(hx, hy, hz)
            .translation(Vector::new(hx, hy, hz))
            .friction(0.8)
            .user_data(TAG_BRICK)
            .build();
        self.physics.insert_collider(brick_collider, Some(brick));
        self.brick = brick;
    }

    /// The arm alone at `q0` (no ground, no brick yet: `brick` is a placeholder handle
    /// the caller replaces). The joints in `driven` are left at 0 for another drive (the
    /// grasp world's fingers); the other followers start at their leaders' values.
    fn arm(robot: &Robot, sim: &SimConfig, q0: &[f64], driven: &[usize]) -> Result<Self> {
        if q0.len() != robot.dof() {
            return Err(Error::Shape {
                context: "initial joint angles",
                expected: robot.dof(),
                got: q0.len(),
            });
        }
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -sim.gravity);
        physics.integration_parameters.dt = sim.dt;
        physics.integration_parameters.num_solver_iterations = sim.solver_iterations;

        let damping = if sim.motor_damping > 0.0 {
            sim.motor_damping
        } else {
            2.0 * sim.motor_stiffness.sqrt()
        };
        let mut values = robot.joint_values(q0);
        for &j in driven {
            values[j] = 0.0;
        }
        robot.apply_mimics(&mut values, driven);
        let bodies = insert_arm_bodies(&mut physics, robot, &values);
        let gains = (sim.motor_stiffness, damping);
        let joints = insert_arm_joints(&mut physics, robot, &bodies, &values, gains)?;
        displace_arm_joints(&mut physics, robot, &joints, &values);
        if let Some((mb, _)) = joints
            .first()
            .and_then(|h| physics.multibody_joints.get_mut(*h))
        {
            mb.forward_kinematics(&physics.bodies, true);
            mb.update_rigid_bodies(&mut physics.bodies, true);
        }
        Ok(World {
            physics,
            bodies,
            joints,
            arm_joints: robot.arm_joints.clone(),
            brick: RigidBodyHandle::invalid(),
            targets: q0.to_vec(),
            stiffness: sim.motor_stiffness,
            damping,
            max_link_speed: sim.max_link_speed,
            adjacent: (robot.joints.iter())
                .map(|j| (j.parent.min(j.child), j.parent.max(j.child)))
                .chain(robot.ignored_pairs.iter().copied())
                .collect(),
            hooks: (!robot.ignored_pairs.is_empty())
                .then(|| IgnoredPairs(robot.ignored_pairs.clone())),
            grasp: None,
            wall: None,
            followers: followers(robot, driven),
        })
    }

    /// Measured arm joint angles, rad.
    pub fn joint_angles(&self) -> Vec<f64> {
        // A revolute joint's angle is its fourth generalised coordinate (after x, y, z).
        self.arm_joints
            .iter()
            .map(|&j| self.joint_coordinate(j, 3))
            .collect()
    }

    /// Generalised coordinate `axis` of joint `j` (robot joint order), NaN if absent.
    fn joint_coordinate(&self, j: usize, axis: usize) -> f64 {
        self.physics
            .multibody_joints
            .get(self.joints[j])
            .and_then(|(mb, link)| mb.link(link))
            .map_or(f64::NAN, |l| f64::from(l.joint.coords()[axis]))
    }

    /// Current motor targets of the arm joints, rad.
    pub fn joint_targets(&self) -> &[f64] {
        &self.targets
    }

    fn set_motor_targets(&mut self, targets: &[f64]) {
        let gains = (self.stiffness, self.damping);
        for (i, &j) in self.arm_joints.iter().enumerate() {
            let handle = self.joints[j];
            set_motor_position(
                &mut self.physics,
                handle,
                JointAxis::AngX,
                targets[i],
                gains,
            );
        }
        for f in &self.followers {
            let leader = match f.leader_on_arm {
                Some(i) => targets[i],
                None => self.joint_coordinate(f.mimic.leader, f.leader_coordinate),
            };
            let target = f.mimic.follow(leader, f.lower, f.upper);
            set_motor_position(
                &mut self.physics,
                self.joints[f.index],
                f.axis,
                target,
                gains,
            );
        }
    }

    /// Advance `substeps` physics steps while the motor targets ramp from the previous
    /// command to `targets` (rad, already rate- and range-limited by the caller).
    pub fn step(&mut self, targets: &[f64], substeps: usize) -> StepReport {
        let start = self.targets.clone();
        let mut report = StepReport::default();
        let mut ramp = vec![0.0; targets.len()];
        for s in 1..=substeps {
            let f = s as f64 / substeps as f64;
            for (r, (a, b)) in ramp.iter_mut().zip(start.iter().zip(targets)) {
                *r = a + (b - a) * f;
            }
            self.set_motor_targets(&ramp);
            self.synchronise_fingers();
            let hooks = WorldHooks {
                ignored: self.hooks.as_ref(),
                materials: self.grasp.as_ref().map(|g| &g.materials),
            };
            if hooks.ignored.is_none() && hooks.materials.is_none() {
                self.physics.step();
            } else {
                self.physics.step_with_events(&hooks, &());
            }
            let c = self.contacts();
            report.contacts.ground |= c.ground;
            report.contacts.brick |= c.brick;
            report.contacts.self_collision |= c.self_collision;
            if !self.is_finite_and_bounded() {
                report.unstable = true;
                break;
            }
        }
        self.targets.copy_from_slice(targets);
        report
    }

    fn is_finite_and_bounded(&self) -> bool {
        // The grasp world's brick is dynamic: it can blow up too.
        let brick = self.grasp.as_ref().map(|_| self.brick);
        let wall = self.wall_bodies();
        self.bodies.iter().chain(brick.iter()).chain(wall).all(|h| {
            self.physics.bodies.get(*h).is_none_or(|b| {
                let v = b.linvel();
                b.position().is_finite() && v.is_finite() && v.length() <= self.max_link_speed
            })
        })
    }

    /// The collider tags of every pair in active contact right now.
    fn touching_tags(&self) -> impl Iterator<Item = (u128, u128)> + '_ {
        let tag = |h: ColliderHandle| self.physics.colliders.get(h).map_or(0, |c| c.user_data);
        self.physics
            .narrow_phase
            .contact_pairs()
            .filter(|pair| pair.has_any_active_contact())
            .map(move |pair| (tag(pair.collider1), tag(pair.collider2)))
    }

    /// The robot bodies (lower index first) of two robot tags when they count as
    /// self-collision (different, not adjacent, not ignored).
    fn self_pair(&self, a: u128, b: u128) -> Option<(usize, usize)> {
        let (i, k) = ((a & 0xFFFF) as usize, (b & 0xFFFF) as usize);
        let p = (i.min(k), i.max(k));
        (i != k && !self.adjacent.contains(&p)).then_some(p)
    }

    /// Contacts active right now.
    pub fn contacts(&self) -> ContactReport {
        let mut r = ContactReport::default();
        let kind = |t: u128| t & !((1u128 << 64) - 1);
        for (a, b) in self.touching_tags() {
            match (kind(a), kind(b)) {
                (TAG_ROBOT, TAG_GROUND) | (TAG_GROUND, TAG_ROBOT) => r.ground = true,
                (TAG_ROBOT, TAG_BRICK) | (TAG_BRICK, TAG_ROBOT) => r.brick = true,
                (TAG_ROBOT, TAG_ROBOT) => {
                    r.self_collision |= self.self_pair(a, b).is_some();
                }
                _ => {}
            }
        }
        r
    }

    /// Robot body pairs (lower index first) touching right now that count as
    /// self-collision: what `robot.ignore_collision_pairs` would have to list.
    pub fn self_contacts(&self) -> Vec<(usize, usize)> {
        let kind = |t: u128| t & !((1u128 << 64) - 1);
        let mut out: Vec<(usize, usize)> = self
            .touching_tags()
            .filter(|&(a, b)| kind(a) == TAG_ROBOT && kind(b) == TAG_ROBOT)
            .filter_map(|(a, b)| self.self_pair(a, b))
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// The simulated pose of body `h` (identity for a handle not in the world, such as
    /// the placeholder brick of a world being built).
    fn pose_of(&self, h: RigidBodyHandle) -> Isometry3<f64> {
        self.physics
            .bodies
            .get(h)
            .map_or(Isometry3::identity(), |b| from_glam_pose(b.position()))
    }

    /// World pose of every robot body (from the simulation, not from kinematics).
    pub fn body_poses(&self) -> Vec<Isometry3<f64>> {
        self.bodies.iter().map(|h| self.pose_of(*h)).collect()
    }

    /// The brick's base-corner pose.
    pub fn brick_pose(&self) -> Isometry3<f64> {
        self.pose_of(self.brick)
    }
}

mod grasp;
mod wall;
pub use grasp::{support_boxes, GraspContacts, GripperCommand, SupportBox};
pub use wall::WallSpec;

#[cfg(test)]
mod tests;
