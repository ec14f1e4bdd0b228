//! URDF text -> [`Robot`]. Parsing is urdf-rs's; this file checks the structure and
//! turns it into bodies and joints, naming the element at fault in every error.

use super::mesh::{MeshCache, MeshPaths};
use super::{ArmKinematics, Body, Joint, JointKind, LinkShape, Mimic, Robot};
use crate::config::MeshCollision;
use crate::error::{Error, Result};
use crate::trajectory::{BodyKind, Geometry, MeshData};
use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;

fn err(element: impl Into<String>, reason: impl Into<String>) -> Error {
    Error::Urdf {
        element: element.into(),
        reason: reason.into(),
    }
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pi, ya),
    )
}

fn finite(element: &str, what: &str, values: &[f64]) -> Result<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(err(element, format!("{what} is not finite")))
    }
}

/// A fixed URDF joint `name` holding link `child` at `origin` in link `parent`'s frame
/// (the joints a converted MJCF adds, the gripper's mount).
pub(super) fn fixed_joint(
    name: &str,
    parent: &str,
    child: &str,
    origin: urdf_rs::Pose,
) -> urdf_rs::Joint {
    urdf_rs::Joint {
        name: name.to_string(),
        joint_type: urdf_rs::JointType::Fixed,
        origin,
        parent: urdf_rs::LinkName {
            link: parent.to_string(),
        },
        child: urdf_rs::LinkName {
            link: child.to_string(),
        },
        axis: urdf_rs::Axis::default(),
        limit: urdf_rs::JointLimit::default(),
        calibration: None,
        dynamics: None,
        mimic: None,
        safety_controller: None,
    }
}

/// How mesh geometry is found and turned into colliders while one URDF loads.
pub(super) struct MeshContext {
    pub paths: MeshPaths,
    pub mode: MeshCollision,
    pub cache: MeshCache,
}

/// A primitive as it is, or a mesh (`Err` for a mesh: the caller loads it).
fn primitive(
    element: &str,
    g: &urdf_rs::Geometry,
) -> Result<std::result::Result<Geometry, MeshRef>> {
    let positive = |v: f64, what: &str| {
        if v.is_finite() && v > 0.0 {
            Ok(v as f32)
        } else {
            Err(err(element, format!("{what} {v} must be positive")))
        }
    };
    Ok(Ok(match g {
        urdf_rs::Geometry::Box { size } => Geometry::Box {
            half_extents: [
                positive(size.0[0], "box size x")? / 2.0,
                positive(size.0[1], "box size y")? / 2.0,
                positive(size.0[2], "box size z")? / 2.0,
            ],
        },
        urdf_rs::Geometry::Cylinder { radius, length } => Geometry::Cylinder {
            radius: positive(*radius, "cylinder radius")?,
            half_length: positive(*length, "cylinder length")? / 2.0,
        },
        urdf_rs::Geometry::Capsule { radius, length } => Geometry::Capsule {
            radius: positive(*radius, "capsule radius")?,
            half_length: positive(*length, "capsule length")? / 2.0,
        },
        urdf_rs::Geometry::Sphere { radius } => Geometry::Sphere {
            radius: positive(*radius, "sphere radius")?,
        },
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let s = scale.map_or([1.0; 3], |v| v.0);
            if s.iter().any(|v| !v.is_finite() || *v == 0.0) {
                return Err(err(
                    element,
                    format!("mesh `{filename}` scale {s:?} must be finite and non-zero"),
                ));
            }
            return Ok(Err(MeshRef {
                filename: filename.clone(),
                scale: s.map(|v| v as f32),
            }));
        }
    }))
}

/// A `<mesh>` element: the file as written and its scale.
struct MeshRef {
    filename: String,
    scale: [f32; 3],
}

/// The shapes of one `<collision>`: a primitive, or a mesh's convex pieces.
fn collision_geometry(
    element: &str,
    g: &urdf_rs::Geometry,
    meshes: &mut MeshContext,
) -> Result<Vec<Geometry>> {
    match primitive(element, g)? {
        Ok(p) => Ok(vec![p]),
        Err(m) => {
            let mesh_err = |why: String| err(element, format!("mesh `{}`: {why}", m.filename));
            let (path, mesh, _) = meshes
                .cache
                .load(&meshes.paths, &m.filename, m.scale)
                .map_err(mesh_err)?;
            let pieces = meshes
                .cache
                .convex_pieces(&path, m.scale, &mesh, meshes.mode)
                .map_err(mesh_err)?;
            Ok(pieces
                .into_iter()
                .map(|mesh| Geometry::Mesh { mesh })
                .collect())
        }
    }
}

/// The shape of one `<visual>` and the colour its mesh file gives, if any.
fn visual_geometry(
    element: &str,
    g: &urdf_rs::Geometry,
    meshes: &mut MeshContext,
) -> Result<(Geometry, Option<[f32; 3]>)> {
    match primitive(element, g)? {
        Ok(p) => Ok((p, None)),
        Err(m) => {
            let (_, mesh, color) = meshes
                .cache
                .load(&meshes.paths, &m.filename, m.scale)
                .map_err(|why| err(element, format!("mesh `{}`: {why}", m.filename)))?;
            Ok((
                Geometry::Mesh {
                    mesh: MeshData::new(mesh),
                },
                color,
            ))
        }
    }
}

/// Per-link data read from the URDF before merging.
struct LinkData {
    mass: f64,
    com: Isometry3<f64>,
    inertia: Matrix3<f64>,
    shapes: Vec<LinkShape>,
    visuals: Vec<LinkShape>,
}

fn material_color(
    m: &Option<urdf_rs::Material>,
    colors: &HashMap<String, [f32; 3]>,
) -> Option<[f32; 3]> {
    m.as_ref().and_then(|m| {
        m.color
            .as_ref()
            .map(|c| [c.rgba.0[0] as f32, c.rgba.0[1] as f32, c.rgba.0[2] as f32])
            .or_else(|| colors.get(&m.name).copied())
    })
}

fn link_data(
    link: &urdf_rs::Link,
    colors: &HashMap<String, [f32; 3]>,
    meshes: &mut MeshContext,
) -> Result<LinkData> {
    let el = format!("link `{}`", link.name);
    let i = &link.inertial;
    let t = &i.inertia;
    finite(
        &el,
        "inertia",
        &[i.mass.value, t.ixx, t.iyy, t.izz, t.ixy, t.ixz, t.iyz],
    )?;
    finite(
        &el,
        "inertial origin",
        &[i.origin.xyz.0, i.origin.rpy.0].concat(),
    )?;
    if i.mass.value < 0.0 {
        return Err(err(&el, format!("mass {} is negative", i.mass.value)));
    }
    // A massive link with a zero principal moment makes the solver divide by zero.
    if i.mass.value > 0.0
        && [i.inertia.ixx, i.inertia.iyy, i.inertia.izz]
            .iter()
            .any(|v| *v <= 0.0)
    {
        return Err(err(
            &el,
            "inertia: ixx, iyy and izz must be positive for a link with mass",
        ));
    }
    let inertia = Matrix3::new(
        i.inertia.ixx,
        i.inertia.ixy,
        i.inertia.ixz,
        i.inertia.ixy,
        i.inertia.iyy,
        i.inertia.iyz,
        i.inertia.ixz,
        i.inertia.iyz,
        i.inertia.izz,
    );
    // Positive diagonals are not enough: products of inertia can make a principal moment
    // negative (a CAD export rounded badly), which the physics would clamp to zero.
    let smallest = inertia.symmetric_eigenvalues().min();
    if i.mass.value > 0.0 && smallest <= 0.0 {
        return Err(err(
            &el,
            format!("inertia is not positive definite (smallest principal moment {smallest:.3e} kg m^2): check ixy, ixz and iyz"),
        ));
    }
    // The visual colour of the first visual with a known material colours every shape.
    let color = link
        .visual
        .iter()
        .find_map(|v| material_color(&v.material, colors))
        .unwrap_or([0.6, 0.6, 0.6]);
    let mut shapes = Vec::with_capacity(link.collision.len());
    for (k, c) in link.collision.iter().enumerate() {
        let cel = format!("link `{}` collision {k}", link.name);
        finite(&cel, "origin", &[c.origin.xyz.0, c.origin.rpy.0].concat())?;
        for geometry in collision_geometry(&cel, &c.geometry, meshes)? {
            shapes.push(LinkShape {
                local: pose(&c.origin),
                geometry,
                color,
            });
        }
    }
    // Each visual keeps its own material; a mesh without one takes its file's colour,
    // then the link's.
    let mut visuals = Vec::with_capacity(link.visual.len());
    for (k, v) in link.visual.iter().enumerate() {
        let vel = format!("link `{}` visual {k}", link.name);
        finite(&vel, "origin", &[v.origin.xyz.0, v.origin.rpy.0].concat())?;
        let (geometry, file_color) = visual_geometry(&vel, &v.geometry, meshes)?;
        visuals.push(LinkShape {
            local: pose(&v.origin),
            geometry,
            color: material_color(&v.material, colors)
                .or(file_color)
                .unwrap_or(color),
        });
    }
    Ok(LinkData {
        mass: i.mass.value,
        com: pose(&i.origin),
        inertia,
        shapes,
        visuals,
    })
}

/// Combine mass properties: `acc` (in the body frame) plus `add` placed by `at`.
fn merge_mass(body: &mut Body, add: &LinkData, at: &Isometry3<f64>) {
    let m_add = add.mass;
    if m_add <= 0.0 {
        return;
    }
    let com_add_iso = at * add.com;
    let c_add = com_add_iso.translation.vector;
    let r = com_add_iso.rotation.to_rotation_matrix();
    let i_add = r.matrix() * add.inertia * r.matrix().transpose();
    let m = body.mass + m_add;
    let c = (body.com * body.mass + c_add * m_add) / m;
    // Parallel-axis theorem to the new centre of mass.
    let shift = |i: Matrix3<f64>, mass: f64, d: Vector3<f64>| {
        i + mass * (Matrix3::identity() * d.dot(&d) - d * d.transpose())
    };
    body.inertia = shift(body.inertia, body.mass, body.com - c) + shift(i_add, m_add, c_add - c);
    body.com = c;
    body.mass = m;
}

fn kind_of(name: &str, on_arm_path: bool, is_root: bool) -> BodyKind {
    let lower = name.to_ascii_lowercase();
    if is_root {
        BodyKind::Base
    } else if lower.contains("finger") || lower.contains("gripper") || lower.contains("hand") {
        BodyKind::Gripper
    } else if on_arm_path {
        BodyKind::Link
    } else {
        BodyKind::Gripper
    }
}

/// Parse URDF text (urdf-rs), refusing a robot without links.
pub(super) fn parse(text: &str) -> Result<urdf_rs::Robot> {
    // `Error::Urdf` prints on one line, whatever the parser's message quotes.
    let parsed = urdf_rs::read_from_string(text)
        .map_err(|e| err("robot", format!("malformed URDF: {e}")))?;
    if parsed.links.is_empty() {
        return Err(err("robot", "no <link> elements"));
    }
    Ok(parsed)
}

/// The colours of the robot-level `<material>` elements, by name.
fn material_colors(parsed: &urdf_rs::Robot) -> HashMap<String, [f32; 3]> {
    parsed
        .materials
        .iter()
        .filter_map(|m| {
            m.color.as_ref().map(|c| {
                (
                    m.name.clone(),
                    [c.rgba.0[0] as f32, c.rgba.0[1] as f32, c.rgba.0[2] as f32],
                )
            })
        })
        .collect()
}

/// The link tree of a URDF, checked: one parent per link, one root, the TCP reached
/// from the root.
struct Tree {
    link_index: HashMap<String, usize>,
    /// The joint (index into the URDF's joints) whose child each link is.
    parent_joint: Vec<Option<usize>>,
    root: usize,
    tcp: usize,
    /// The links from the TCP up to the root.
    path_links: Vec<usize>,
    on_path: Vec<bool>,
}

impl Tree {
    fn check(parsed: &urdf_rs::Robot, tcp_link: &str) -> Result<Tree> {
        let mut link_index = HashMap::new();
        for (i, l) in parsed.links.iter().enumerate() {
            if link_index.insert(l.name.clone(), i).is_some() {
                return Err(err(format!("link `{}`", l.name), "defined twice"));
            }
        }
        let parent_joint = parent_joints(parsed, &link_index)?;
        let roots: Vec<usize> = (0..parsed.links.len())
            .filter(|&i| parent_joint[i].is_none())
            .collect();
        if roots.len() != 1 {
            let names: Vec<&str> = roots
                .iter()
                .map(|&i| parsed.links[i].name.as_str())
                .collect();
            return Err(err(
                "robot",
                format!("expected one root link, found {}: {names:?}", roots.len()),
            ));
        }
        let root = roots[0];
        let tcp = *link_index
            .get(tcp_link)
            .ok_or_else(|| err(format!("link `{tcp_link}`"), "the TCP link does not exist"))?;
        // Path root -> tcp (detects cycles: a walk longer than the link count).
        let mut path_links = vec![tcp];
        let mut cur = tcp;
        while let Some(j) = parent_joint[cur] {
            cur = link_index[&parsed.joints[j].parent.link];
            path_links.push(cur);
            if path_links.len() > parsed.links.len() {
                return Err(err("robot", "the joints form a cycle"));
            }
        }
        if cur != root {
            return Err(err(
                format!("link `{tcp_link}`"),
                "not connected to the root",
            ));
        }
        let on_path = (0..parsed.links.len())
            .map(|i| path_links.contains(&i))
            .collect();
        Ok(Tree {
            link_index,
            parent_joint,
            root,
            tcp,
            path_links,
            on_path,
        })
    }
}

/// For each link, the joint whose child it is; a joint naming a missing link, a link
/// with two parents or a joint defined twice is an error.
fn parent_joints(
    parsed: &urdf_rs::Robot,
    link_index: &HashMap<String, usize>,
) -> Result<Vec<Option<usize>>> {
    let mut parent_joint: Vec<Option<usize>> = vec![None; parsed.links.len()];
    let mut joint_names = std::collections::HashSet::new();
    for (j, joint) in parsed.joints.iter().enumerate() {
        let el = format!("joint `{}`", joint.name);
        // A name is how `<mimic>` finds its leader.
        if !joint_names.insert(joint.name.as_str()) {
            return Err(err(&el, "defined twice"));
        }
        let p = *link_index.get(&joint.parent.link).ok_or_else(|| {
            err(
                &el,
                format!("parent link `{}` does not exist", joint.parent.link),
            )
        })?;
        let c = *link_index.get(&joint.child.link).ok_or_else(|| {
            err(
                &el,
                format!("child link `{}` does not exist", joint.child.link),
            )
        })?;
        if p == c {
            return Err(err(&el, "parent and child are the same link"));
        }
        if parent_joint[c].replace(j).is_some() {
            return Err(err(
                &el,
                format!("link `{}` has two parent joints", joint.child.link),
            ));
        }
        finite(
            &el,
            "origin",
            &[joint.origin.xyz.0, joint.origin.rpy.0].concat(),
        )?;
    }
    Ok(parent_joint)
}

/// The walk from the root that makes the bodies (a link plus the links fixed to it) and
/// the moving joints between them.
struct BodyWalk<'a> {
    parsed: &'a urdf_rs::Robot,
    tree: &'a Tree,
    colors: HashMap<String, [f32; 3]>,
    bodies: Vec<Body>,
    joints: Vec<Joint>,
    /// body_of[link] = (body index, link frame in the body frame)
    body_of: Vec<Option<(usize, Isometry3<f64>)>>,
    /// The index into `joints` of each URDF joint that moves.
    joint_of_urdf: Vec<Option<usize>>,
}

impl<'a> BodyWalk<'a> {
    fn run(parsed: &'a urdf_rs::Robot, tree: &'a Tree, meshes: &mut MeshContext) -> Result<Self> {
        let mut walk = BodyWalk {
            parsed,
            tree,
            colors: material_colors(parsed),
            bodies: Vec::new(),
            joints: Vec::new(),
            body_of: vec![None; parsed.links.len()],
            joint_of_urdf: vec![None; parsed.joints.len()],
        };
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); parsed.links.len()];
        for (j, joint) in parsed.joints.iter().enumerate() {
            children[tree.link_index[&joint.parent.link]].push(j);
        }
        let root = tree.root;
        walk.body_of[root] = Some((walk.new_body(root, meshes)?, Isometry3::identity()));
        // Breadth-first from the root, merging fixed children into their parent's body.
        let mut queue = std::collections::VecDeque::from([root]);
        while let Some(link) = queue.pop_front() {
            let (body, link_in_body) =
                walk.body_of[link].ok_or_else(|| err("robot", "internal: unvisited link"))?;
            for &j in &children[link] {
                let joint = &parsed.joints[j];
                let child = tree.link_index[&joint.child.link];
                let origin = link_in_body * pose(&joint.origin);
                if joint.joint_type == urdf_rs::JointType::Fixed {
                    walk.merge_fixed(body, child, origin, meshes)?;
                } else {
                    walk.add_moving(j, body, child, origin, meshes)?;
                }
                queue.push_back(child);
            }
        }
        // With one root and one parent per link, a link the walk from the root never
        // reached sits on a cycle of joints (off the TCP's path, checked before).
        if let Some(lost) = (0..parsed.links.len()).find(|&i| walk.body_of[i].is_none()) {
            return Err(err(
                format!("link `{}`", parsed.links[lost].name),
                "not reached from the root: its joints form a cycle",
            ));
        }
        Ok(walk)
    }

    /// A new body headed by `link`.
    fn new_body(&mut self, link: usize, meshes: &mut MeshContext) -> Result<usize> {
        let l = &self.parsed.links[link];
        let data = link_data(l, &self.colors, meshes)?;
        let mut b = Body {
            name: l.name.clone(),
            merged_links: vec![l.name.clone()],
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
            shapes: data.shapes.clone(),
            visuals: data.visuals.clone(),
            kind: kind_of(&l.name, self.tree.on_path[link], link == self.tree.root),
        };
        merge_mass(&mut b, &data, &Isometry3::identity());
        self.bodies.push(b);
        Ok(self.bodies.len() - 1)
    }

    /// The link `child`, fixed at `origin` in body `body`, joins that body.
    fn merge_fixed(
        &mut self,
        body: usize,
        child: usize,
        origin: Isometry3<f64>,
        meshes: &mut MeshContext,
    ) -> Result<()> {
        let data = link_data(&self.parsed.links[child], &self.colors, meshes)?;
        let b = &mut self.bodies[body];
        b.merged_links.push(self.parsed.links[child].name.clone());
        let moved = |s: &LinkShape| LinkShape {
            local: origin * s.local,
            ..s.clone()
        };
        b.shapes.extend(data.shapes.iter().map(moved));
        b.visuals.extend(data.visuals.iter().map(moved));
        merge_mass(b, &data, &origin);
        self.body_of[child] = Some((body, origin));
        Ok(())
    }

    /// The URDF joint `j` moves `child` (a new body) relative to body `body`.
    fn add_moving(
        &mut self,
        j: usize,
        body: usize,
        child: usize,
        origin: Isometry3<f64>,
        meshes: &mut MeshContext,
    ) -> Result<()> {
        let joint = &self.parsed.joints[j];
        let el = format!("joint `{}`", joint.name);
        let kind = match joint.joint_type {
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => JointKind::Revolute,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            ref other => return Err(err(&el, format!("joint type {other:?} is not supported"))),
        };
        let axis_v = Vector3::from(joint.axis.xyz.0);
        finite(&el, "axis", axis_v.as_slice())?;
        let axis = Unit::try_new(axis_v, 1e-9).ok_or_else(|| err(&el, "axis has zero length"))?;
        let (lower, upper) = if joint.joint_type == urdf_rs::JointType::Continuous {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            (joint.limit.lower, joint.limit.upper)
        };
        if lower.is_nan() || upper.is_nan() || lower > upper {
            return Err(err(&el, format!("limit lower {lower} > upper {upper}")));
        }
        // What a revolute or prismatic joint without `<limit>` reads as: a joint that
        // would count as moving but never move.
        if lower == upper {
            return Err(err(
                &el,
                format!("has no range of motion (lower = upper = {lower}; a joint without <limit> reads so before URDF 1.2): give it its limits, or make it a fixed joint"),
            ));
        }
        if kind == JointKind::Prismatic && self.tree.on_path[child] {
            return Err(err(&el, "prismatic joints between the root and the TCP are not supported (arms must be revolute chains)"));
        }
        let positive_or_inf = |v: f64| {
            if v.is_finite() && v > 0.0 {
                v
            } else {
                f64::INFINITY
            }
        };
        let child_body = self.new_body(child, meshes)?;
        self.body_of[child] = Some((child_body, Isometry3::identity()));
        self.joint_of_urdf[j] = Some(self.joints.len());
        self.joints.push(Joint {
            name: joint.name.clone(),
            kind,
            parent: body,
            child: child_body,
            origin,
            axis,
            lower,
            upper,
            max_velocity: positive_or_inf(joint.limit.velocity),
            max_effort: positive_or_inf(joint.limit.effort),
            // Set once every joint has its index.
            mimic: None,
        });
        Ok(())
    }
}

/// A parsed URDF -> [`Robot`], with `tcp_link` as the tool centre point.
pub(super) fn build(
    parsed: &urdf_rs::Robot,
    tcp_link: &str,
    meshes: &mut MeshContext,
) -> Result<Robot> {
    let tree = Tree::check(parsed, tcp_link)?;
    let BodyWalk {
        bodies,
        mut joints,
        body_of,
        joint_of_urdf,
        ..
    } = BodyWalk::run(parsed, &tree, meshes)?;
    // Arm joints: moving joints on the root -> tcp path, root first.
    let mut arm_joints: Vec<usize> = tree
        .path_links
        .iter()
        .rev()
        .filter_map(|&l| tree.parent_joint[l].and_then(|j| joint_of_urdf[j]))
        .collect();
    arm_joints.dedup();
    if arm_joints.is_empty() {
        return Err(err(
            format!("link `{tcp_link}`"),
            "no moving joint between the root and the TCP",
        ));
    }
    resolve_mimics(&parsed.joints, &joint_of_urdf, &arm_joints, &mut joints)?;
    let (tcp_body, tcp_offset) =
        body_of[tree.tcp].ok_or_else(|| err("robot", "internal: TCP not visited"))?;
    let kinematics = ArmKinematics::new(&joints, &arm_joints, tcp_body, tcp_offset)?;
    Ok(Robot {
        ignored_pairs: Vec::new(),
        name: parsed.name.clone(),
        bodies,
        joints,
        arm_joints,
        tcp_body,
        tcp_offset,
        kinematics,
    })
}

/// Give every moving joint with `<mimic>` its [`Mimic`], or refuse one that names no
/// moving joint, itself, or a follower (chains), and an arm joint that follows: the
/// arm's joints are its independent degrees of freedom.
fn resolve_mimics(
    urdf_joints: &[urdf_rs::Joint],
    joint_of_urdf: &[Option<usize>],
    arm_joints: &[usize],
    joints: &mut [Joint],
) -> Result<()> {
    let by_name: HashMap<&str, usize> = urdf_joints
        .iter()
        .enumerate()
        .map(|(u, j)| (j.name.as_str(), u))
        .collect();
    for (u, joint) in urdf_joints.iter().enumerate() {
        let (Some(m), Some(follower)) = (&joint.mimic, joint_of_urdf[u]) else {
            continue;
        };
        let el = format!("joint `{}`", joint.name);
        let named = |why: &str| err(&el, format!("<mimic joint=\"{}\">: {why}", m.joint));
        let leader_urdf = *by_name
            .get(m.joint.as_str())
            .ok_or_else(|| named("no joint has that name"))?;
        let leader = joint_of_urdf[leader_urdf]
            .ok_or_else(|| named("that joint is fixed, so there is nothing to follow"))?;
        if leader == follower {
            return Err(named("a joint cannot follow itself"));
        }
        if urdf_joints[leader_urdf].mimic.is_some() {
            return Err(named(
                "that joint follows another in turn (chains of <mimic> are not supported: name the first leader)",
            ));
        }
        if arm_joints.contains(&follower) {
            return Err(named(
                "it is an arm joint (between the root and the TCP), and the arm's joints are driven one by one: coupled arm joints are not supported",
            ));
        }
        let multiplier = m.multiplier.unwrap_or(1.0);
        let offset = m.offset.unwrap_or(0.0);
        finite(&el, "<mimic> multiplier or offset", &[multiplier, offset])?;
        joints[follower].mimic = Some(Mimic {
            leader,
            multiplier,
            offset,
        });
    }
    Ok(())
}
