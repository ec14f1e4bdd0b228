//! MJCF (MuJoCo XML) -> the same parsed description a URDF gives, so that mounting a
//! gripper, merging fixed links, meshes and the checks of `urdf.rs` apply unchanged.
//!
//! Parsing is mjcf-rs's (after `<include>`s are inlined here): it bakes `<default>` classes and
//! `childclass` into every element, turns angles into radians (`<compiler angle>`) and
//! every orientation (`quat`, `euler` with `eulerseq`, `axisangle`, `xyaxes`, `zaxis`) into
//! a quaternion. This file picks the robot out of the world and rewrites it as URDF links
//! and joints:
//!
//! * The robot is the tree under the top-level body (a child of `<worldbody>`) that holds
//!   the TCP (else the gripper's mount; else the only top-level body); other top-level bodies (a table, a mocap target, free objects) are left out,
//!   as are geoms on the world itself. The arm stands at the workcell's origin: the
//!   top-level body's own `pos`/`quat` is not applied.
//! * A body is a link named as the body. Its joints, in order, become a chain of moving
//!   joints (through massless links named `BODY/JOINT`), each about its own anchor `pos`;
//!   a body without joints is fixed to its parent. The body frame is MuJoCo's at
//!   `qpos = ref`, so joint value 0 here is `ref` there, and a range is shifted by `-ref`.
//!   A hinge without limits is continuous; a slide or free or ball joint must have limits
//!   (slides) or be held by `robot.fixed_joints`.
//! * A geom is a visual and, unless `contype = conaffinity = 0`, a collision shape:
//!   sphere, capsule, cylinder, box (with `size` or `fromto`) and mesh (STL, OBJ; scaled by
//!   `<mesh scale>`, found through `meshdir`/`assetdir`). Its colour is its `rgba`, else
//!   its material's.
//! * Mass: `<inertial>` where given; otherwise (or with `<compiler
//!   inertiafromgeom="true">`) from the geoms, as MuJoCo does: each geom's `mass`, else its
//!   `density` (1000 kg/m^3) times its volume (a mesh's convex hull).
//! * Every named site becomes a link fixed to its body, so the TCP (`robot.tcp_link`) and
//!   a gripper's mount may name a body or a site.
//! * `<contact><exclude>` pairs inside the robot never collide.
//!
//! Actuators, sensors, tendons, equality constraints, cameras, lights and options are not
//! kinematics and are ignored; ellipsoid, plane, height-field and SDF geoms, inline meshes
//! and mesh `refpos`/`refquat` are refused by name.

use super::mesh::{MeshCache, MeshPaths};
use crate::error::{Error, Result};
use mjcf_rs::body::{Geom, GeomType, InertiaSpec, JointType};
use mjcf_rs::Model;
use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// The smallest principal moment (kg m^2) given to a body fixed to its parent whose
/// `<inertial>` has mass but no moment (a sensor written as a point mass); MuJoCo accepts
/// those on welded bodies, and merged into the parent it changes nothing measurable.
const POINT_MASS_MOMENT: f64 = 1e-12;

fn err(element: impl Into<String>, reason: impl Into<String>) -> Error {
    Error::Mjcf {
        element: element.into(),
        reason: reason.into(),
    }
}

/// An MJCF arm as a parsed URDF, and the body pairs its `<contact><exclude>` names.
pub(super) struct Converted {
    pub robot: urdf_rs::Robot,
    pub excluded_pairs: Vec<[String; 2]>,
}

/// Read the MJCF file at `path` (includes and meshes relative to its folder).
/// `anchors` name the TCP and the link a gripper mounts on (bodies or sites): the robot
/// is the top-level body that holds them.
pub(super) fn read(path: &Path, anchors: &[&str], fixed: &[String]) -> Result<Converted> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::io("read MJCF", path.display().to_string(), e))?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    parse(&text, &dir, anchors, fixed)
}

/// MJCF text whose includes and meshes resolve from `dir`.
pub(super) fn parse(
    text: &str,
    dir: &Path,
    anchors: &[&str],
    fixed: &[String],
) -> Result<Converted> {
    let text = inline_includes(text, dir, 0)?;
    let model = Model::from_str(&text, dir).map_err(|e| err("model", e.to_string()))?;
    Converter {
        model: &model,
        dir,
        fixed,
        meshes: MeshCache::default(),
        paths: MeshPaths::new(None, &[]),
    }
    .run(anchors)
}

/// How deep `<include>`s may nest (a file that includes itself stops here).
const INCLUDE_DEPTH: usize = 16;

/// `text` with every `<include file="...">` replaced by the children of that file's
/// `<mujoco>` root, as MuJoCo does (paths relative to the main file's folder `dir`).
/// mjcf-rs inlines includes only where a whole section (`<asset>`, `<default>`) comes
/// in, not a file of `<body>` elements included inside `<worldbody>`, which is how
/// Gymnasium-Robotics' Fetch is written, so they are inlined here first.
fn inline_includes(text: &str, dir: &Path, depth: usize) -> Result<String> {
    let doc = roxmltree::Document::parse(text).map_err(|e| err("model", format!("XML: {e}")))?;
    let mut includes: Vec<(std::ops::Range<usize>, String)> = doc
        .descendants()
        .filter(|n| n.has_tag_name("include"))
        .map(|n| {
            (
                n.range(),
                n.attribute("file").unwrap_or_default().to_string(),
            )
        })
        .collect();
    if includes.is_empty() {
        return Ok(text.to_string());
    }
    if depth >= INCLUDE_DEPTH {
        return Err(err(
            "<include>",
            format!(
                "includes nest deeper than {INCLUDE_DEPTH} files (a file that includes itself?)"
            ),
        ));
    }
    let mut out = text.to_string();
    // From the last to the first, so the earlier ranges stay where they are.
    includes.sort_by_key(|(range, _)| std::cmp::Reverse(range.start));
    for (range, file) in includes {
        let el = format!("<include file=\"{file}\">");
        if file.is_empty() {
            return Err(err(el, "has no file"));
        }
        let path = dir.join(&file);
        let included = std::fs::read_to_string(&path)
            .map_err(|e| err(&el, format!("cannot read {}: {e}", path.display())))?;
        let included = inline_includes(&included, dir, depth + 1)?;
        let inner_doc =
            roxmltree::Document::parse(&included).map_err(|e| err(&el, format!("XML: {e}")))?;
        let root = inner_doc.root_element();
        if !root.has_tag_name("mujoco") {
            return Err(err(&el, "the included file's root is not <mujoco>"));
        }
        let inner = match (root.first_child(), root.last_child()) {
            (Some(first), Some(last)) => &included[first.range().start..last.range().end],
            _ => "",
        };
        out.replace_range(range, inner);
    }
    Ok(out)
}

fn isometry(p: &mjcf_rs::Pose) -> Isometry3<f64> {
    let (t, q) = (p.translation, p.rotation);
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::new_normalize(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

fn urdf_pose(p: &Isometry3<f64>) -> urdf_rs::Pose {
    let (r, pitch, y) = p.rotation.euler_angles();
    let t = p.translation.vector;
    urdf_rs::Pose {
        xyz: urdf_rs::Vec3([t.x, t.y, t.z]),
        rpy: urdf_rs::Vec3([r, pitch, y]),
    }
}

/// A geom's shape in URDF terms, its pose in the body frame and its mass properties per
/// unit density: volume, centre (geom frame) and inertia about it (geom axes, per kg/m^3).
struct GeomShape {
    geometry: urdf_rs::Geometry,
    local: Isometry3<f64>,
    volume: f64,
    com: Vector3<f64>,
    unit_inertia: Matrix3<f64>,
}

struct Converter<'a> {
    model: &'a Model,
    dir: &'a Path,
    fixed: &'a [String],
    meshes: MeshCache,
    paths: MeshPaths,
}

impl Converter<'_> {
    fn body_name(&self, id: usize) -> String {
        self.model.bodies[id]
            .body
            .name
            .clone()
            .unwrap_or_else(|| format!("body{id}"))
    }

    /// The body that holds the body or site `name`, if any.
    fn holder(&self, name: &str) -> Option<usize> {
        self.model
            .body_id_by_name(name)
            .or_else(|| self.model.site_by_name(name).map(|(b, _)| b))
    }

    /// The top-level body (a child of the world) above body `id`.
    fn top_level(&self, mut id: usize) -> usize {
        while let Some(parent) = self.model.bodies[id].parent.filter(|&p| p != 0) {
            id = parent;
        }
        id
    }

    /// The robot's root: the top-level body holding the first of `anchors` (the TCP, the
    /// gripper's mount) that the model has, else the one top-level body there is.
    fn root(&self, anchors: &[&str]) -> Result<usize> {
        if let Some(name) = anchors.iter().find(|a| self.holder(a).is_some()) {
            let holder = self.holder(name).unwrap_or(0);
            if holder == 0 {
                return Err(err(
                    format!("site `{name}`"),
                    "is on the world body: the TCP and the mount must be on the arm",
                ));
            }
            return Ok(self.top_level(holder));
        }
        let tops: Vec<usize> = (1..self.model.bodies.len())
            .filter(|&b| self.model.bodies[b].parent == Some(0))
            .collect();
        match tops[..] {
            [one] => Ok(one),
            _ => {
                let sites: Vec<&str> = self
                    .model
                    .bodies
                    .iter()
                    .flat_map(|e| e.body.sites.iter().filter_map(|s| s.name.as_deref()))
                    .collect();
                Err(err(
                    format!(
                        "robot.tcp_link `{}`",
                        anchors.first().copied().unwrap_or_default()
                    ),
                    format!("names no body or site of the model (its sites: {sites:?})"),
                ))
            }
        }
    }

    fn run(mut self, anchors: &[&str]) -> Result<Converted> {
        let model = self.model;
        let root = self.root(anchors)?;
        let mut robot = urdf_rs::Robot {
            name: model.name.clone().unwrap_or_else(|| self.body_name(root)),
            version: None,
            links: Vec::new(),
            joints: Vec::new(),
            materials: Vec::new(),
        };
        let mut members = Vec::new();
        let mut queue = std::collections::VecDeque::from([root]);
        while let Some(id) = queue.pop_front() {
            members.push(id);
            self.add_body(id, id == root, &mut robot)?;
            for (child, entry) in model.bodies.iter().enumerate() {
                if entry.parent == Some(id) {
                    queue.push_back(child);
                }
            }
        }
        // Named sites become links fixed to their bodies (a TCP, a flange to mount on),
        // unless a body has the name already (MuJoCo keeps their names apart).
        for &id in &members {
            for site in &model.bodies[id].body.sites {
                let Some(name) = site.name.as_deref() else {
                    continue;
                };
                if robot.links.iter().any(|l| l.name == name) {
                    if anchors.contains(&name) && model.body_id_by_name(name).is_none() {
                        return Err(err(
                            format!("site `{name}`"),
                            "has the name of a link the robot already has (BODY/JOINT)",
                        ));
                    }
                    continue;
                }
                robot.links.push(massless_link(name));
                robot.joints.push(fixed_joint(
                    &format!("{name}_site"),
                    &self.body_name(id),
                    name,
                    &isometry(&site.pose),
                ));
            }
        }
        let names: HashSet<String> = members.iter().map(|&b| self.body_name(b)).collect();
        let excluded_pairs = model
            .contact
            .excludes
            .iter()
            .filter(|e| names.contains(&e.body1) && names.contains(&e.body2))
            .map(|e| [e.body1.clone(), e.body2.clone()])
            .collect();
        Ok(Converted {
            robot,
            excluded_pairs,
        })
    }

    /// The body `id` as a link, and the joints that connect it to its parent (for the
    /// root: to a massless `world` link, if it has joints).
    fn add_body(&mut self, id: usize, is_root: bool, robot: &mut urdf_rs::Robot) -> Result<()> {
        let model = self.model;
        let body = &model.bodies[id].body;
        let name = self.body_name(id);
        let el = format!("body `{name}`");
        let mut link = urdf_rs::Link {
            name: name.clone(),
            inertial: urdf_rs::Inertial::default(),
            visual: Vec::new(),
            collision: Vec::new(),
        };
        let mut shapes = Vec::with_capacity(body.geoms.len());
        for (k, g) in body.geoms.iter().enumerate() {
            let gel = match &g.name {
                Some(n) => format!("{el} geom `{n}`"),
                None => format!("{el} geom {k}"),
            };
            let shape = self.geom_shape(&gel, g)?;
            let origin = urdf_pose(&shape.local);
            link.visual.push(urdf_rs::Visual {
                name: g.name.clone(),
                origin: origin.clone(),
                geometry: shape.geometry.clone(),
                material: Some(urdf_rs::Material {
                    name: String::new(),
                    color: Some(urdf_rs::Color {
                        rgba: urdf_rs::Vec4(self.color(g)),
                    }),
                    texture: None,
                }),
            });
            if g.contype != 0 || g.conaffinity != 0 {
                link.collision.push(urdf_rs::Collision {
                    name: g.name.clone(),
                    origin,
                    geometry: shape.geometry.clone(),
                });
            }
            shapes.push((g, shape));
        }
        link.inertial = self.inertial(&el, body, &shapes)?;
        robot.links.push(link);

        let parent = if is_root {
            if body.joints.is_empty() {
                return Ok(());
            }
            let world = unique_name("world", robot);
            robot.links.push(massless_link(&world));
            world
        } else {
            let parent_id = model.bodies[id].parent.unwrap_or(0);
            self.body_name(parent_id)
        };
        // The root's own placement in the world is dropped: the arm stands at the origin.
        let body_pose = if is_root {
            Isometry3::identity()
        } else {
            isometry(&body.pose)
        };
        self.add_joints(id, &name, &parent, body_pose, robot)
    }

    /// The chain parent -> (each joint of body `name`, about its anchor) -> the body.
    fn add_joints(
        &self,
        id: usize,
        name: &str,
        parent: &str,
        body_pose: Isometry3<f64>,
        robot: &mut urdf_rs::Robot,
    ) -> Result<()> {
        let joints = &self.model.bodies[id].body.joints;
        if joints.is_empty() {
            robot.joints.push(fixed_joint(
                &format!("{name}_fixed"),
                parent,
                name,
                &body_pose,
            ));
            return Ok(());
        }
        let mut from = parent.to_string();
        // Where the frame of `from` sits relative to the body frame's parent-side origin.
        let mut origin = body_pose;
        for (k, j) in joints.iter().enumerate() {
            let jname = j.name.clone().unwrap_or_else(|| format!("{name}_joint{k}"));
            let el = format!("joint `{jname}`");
            let anchor = Translation3::new(j.pos[0], j.pos[1], j.pos[2]);
            let last = k + 1 == joints.len();
            let at_anchor = origin * Isometry3::from_parts(anchor, UnitQuaternion::identity());
            let to = if last && j.pos == [0.0; 3] {
                name.to_string()
            } else {
                format!("{name}/{jname}")
            };
            if to != name {
                robot.links.push(massless_link(&to));
            }
            let held = self.fixed.contains(&jname);
            let mut joint = fixed_joint(&jname, &from, &to, &at_anchor);
            if !held {
                let limited = j
                    .limited
                    .resolve(self.model.compiler.autolimits, j.range.is_some());
                let range = match (limited, j.range) {
                    (true, Some([lo, hi])) if lo < hi => Some((lo - j.ref_, hi - j.ref_)),
                    (true, Some([lo, hi])) => {
                        return Err(err(
                            &el,
                            format!("range {lo} {hi} leaves it no motion: widen it, or hold the joint with robot.fixed_joints"),
                        ));
                    }
                    (true, None) => {
                        return Err(err(&el, "is limited but has no range"));
                    }
                    (false, _) => None,
                };
                joint.axis = urdf_rs::Axis {
                    xyz: urdf_rs::Vec3(j.axis),
                };
                match (j.type_, range) {
                    (JointType::Hinge, None) => joint.joint_type = urdf_rs::JointType::Continuous,
                    (JointType::Hinge, Some((lo, hi))) | (JointType::Slide, Some((lo, hi))) => {
                        joint.joint_type = if j.type_ == JointType::Hinge {
                            urdf_rs::JointType::Revolute
                        } else {
                            urdf_rs::JointType::Prismatic
                        };
                        joint.limit.lower = lo;
                        joint.limit.upper = hi;
                    }
                    (JointType::Slide, None) => {
                        return Err(err(
                            &el,
                            "a slide joint without a range is not supported: give it range=\"lo hi\", or hold it with robot.fixed_joints",
                        ));
                    }
                    (other, _) => {
                        return Err(err(
                            &el,
                            format!("{other:?} joints are not supported (hinge and slide are): hold it with robot.fixed_joints"),
                        ));
                    }
                }
            }
            robot.joints.push(joint);
            if to == name {
                return Ok(());
            }
            from = to;
            // The next joint's frame starts back at the body frame's origin.
            origin = Isometry3::from_parts(anchor.inverse(), UnitQuaternion::identity());
        }
        robot
            .joints
            .push(fixed_joint(&format!("{name}_anchor"), &from, name, &origin));
        Ok(())
    }

    /// The colour a geom is drawn in: its `rgba`, else its material's, else MuJoCo's grey.
    fn color(&self, g: &Geom) -> [f64; 4] {
        g.rgba
            .or_else(|| {
                g.material
                    .as_deref()
                    .and_then(|m| self.model.assets.material(m))
                    .and_then(|m| m.rgba)
            })
            .unwrap_or([0.5, 0.5, 0.5, 1.0])
    }

    fn geom_shape(&mut self, el: &str, g: &Geom) -> Result<GeomShape> {
        let positive = |v: f64, what: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(err(el, format!("{what} {v} must be positive")))
            }
        };
        // `fromto` places a capsule, cylinder or box between two points, its z axis along them.
        let (local, half_length) = match (g.fromto, g.type_) {
            (Some(ft), GeomType::Capsule | GeomType::Cylinder | GeomType::Box) => {
                let (a, b) = (
                    Vector3::new(ft[0], ft[1], ft[2]),
                    Vector3::new(ft[3], ft[4], ft[5]),
                );
                let d = b - a;
                let rotation =
                    UnitQuaternion::rotation_between(&Vector3::z(), &d).unwrap_or_else(|| {
                        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                    });
                (
                    Isometry3::from_parts(Translation3::from((a + b) / 2.0), rotation),
                    positive(d.norm() / 2.0, "fromto length")?,
                )
            }
            (Some(_), other) => {
                return Err(err(
                    el,
                    format!("fromto on a {other:?} geom is not supported"),
                ))
            }
            (None, _) => (isometry(&g.pose), g.size[1]),
        };
        if g.mesh.is_some() && g.type_ != GeomType::Mesh {
            return Err(err(
                el,
                format!(
                    "a {:?} fitted to a mesh is not supported: use type=\"mesh\"",
                    g.type_
                ),
            ));
        }
        use std::f64::consts::PI;
        let (geometry, volume, com, unit_inertia) = match g.type_ {
            GeomType::Sphere => {
                let r = positive(g.size[0], "sphere radius")?;
                let v = 4.0 / 3.0 * PI * r.powi(3);
                (
                    urdf_rs::Geometry::Sphere { radius: r },
                    v,
                    Vector3::zeros(),
                    Matrix3::identity() * (0.4 * v * r * r),
                )
            }
            GeomType::Box => {
                let (a, b) = (
                    positive(g.size[0], "box half size x")?,
                    positive(g.size[1], "box half size y")?,
                );
                let c = if g.fromto.is_some() {
                    half_length
                } else {
                    positive(g.size[2], "box half size z")?
                };
                let v = 8.0 * a * b * c;
                (
                    urdf_rs::Geometry::Box {
                        size: urdf_rs::Vec3([2.0 * a, 2.0 * b, 2.0 * c]),
                    },
                    v,
                    Vector3::zeros(),
                    Matrix3::from_diagonal(&Vector3::new(b * b + c * c, a * a + c * c, a * a + b * b))
                        * (v / 3.0),
                )
            }
            GeomType::Cylinder => {
                let r = positive(g.size[0], "cylinder radius")?;
                let h = positive(half_length, "cylinder half length")?;
                let v = PI * r * r * 2.0 * h;
                let side = v * (3.0 * r * r + 4.0 * h * h) / 12.0;
                (
                    urdf_rs::Geometry::Cylinder {
                        radius: r,
                        length: 2.0 * h,
                    },
                    v,
                    Vector3::zeros(),
                    Matrix3::from_diagonal(&Vector3::new(side, side, v * r * r / 2.0)),
                )
            }
            GeomType::Capsule => {
                let r = positive(g.size[0], "capsule radius")?;
                let h = positive(half_length, "capsule half length")?;
                let l = 2.0 * h;
                let cylinder = PI * r * r * l;
                let ends = 4.0 / 3.0 * PI * r.powi(3);
                // The cylinder, and the two half balls at +-h (parallel axes from their
                // own centres 3r/8 further out).
                let side = cylinder * (l * l / 12.0 + r * r / 4.0)
                    + ends * (0.4 * r * r + l * l / 4.0 + 3.0 * l * r / 8.0);
                (
                    urdf_rs::Geometry::Capsule { radius: r, length: l },
                    cylinder + ends,
                    Vector3::zeros(),
                    Matrix3::from_diagonal(&Vector3::new(
                        side,
                        side,
                        cylinder * r * r / 2.0 + ends * 0.4 * r * r,
                    )),
                )
            }
            GeomType::Mesh => self.mesh_shape(el, g)?,
            other => {
                return Err(err(
                    el,
                    format!("{other:?} geoms are not supported (sphere, capsule, cylinder, box and mesh are)"),
                ))
            }
        };
        Ok(GeomShape {
            geometry,
            local,
            volume,
            com,
            unit_inertia,
        })
    }

    /// A mesh geom: the file (absolute, as the URDF reader then finds it) and the mass
    /// properties of its convex hull, as MuJoCo's default `inertia="convex"` takes them.
    fn mesh_shape(
        &mut self,
        el: &str,
        g: &Geom,
    ) -> Result<(urdf_rs::Geometry, f64, Vector3<f64>, Matrix3<f64>)> {
        let name = g.mesh.as_deref().unwrap_or_default();
        let mesh = self
            .model
            .assets
            .mesh(name)
            .ok_or_else(|| err(el, format!("mesh `{name}` is not an <asset> mesh")))?;
        let mel = format!("mesh `{name}`");
        if mesh.inline_vertices.is_some() {
            return Err(err(&mel, "inline vertex data is not supported: use file="));
        }
        let identity = mesh.refpose.translation.length() < 1e-12
            && (mesh.refpose.rotation.w.abs() - 1.0).abs() < 1e-12;
        if !identity {
            return Err(err(&mel, "refpos and refquat are not supported"));
        }
        let file = self
            .model
            .resolve_mesh_file(mesh, self.dir)
            .ok_or_else(|| err(&mel, "has no file"))?;
        let filename = file.display().to_string();
        let scale = mesh.scale;
        if scale.iter().any(|s| !s.is_finite() || *s == 0.0) {
            return Err(err(
                &mel,
                format!("scale {scale:?} must be finite and non-zero"),
            ));
        }
        let scale32 = scale.map(|s| s as f32);
        let (_, triangles, _) = self
            .meshes
            .load(&self.paths, &filename, scale32)
            .map_err(|why| err(&mel, why))?;
        let points: Vec<parry3d::math::Vector> = triangles
            .vertices
            .iter()
            .map(|v| parry3d::math::Vector::new(v[0], v[1], v[2]))
            .collect();
        let (volume, com, inertia) = match parry3d::transformation::try_convex_hull(&points) {
            Ok((vertices, indices)) if vertices.len() >= 4 => {
                let m = parry3d::mass_properties::MassProperties::from_convex_polyhedron(
                    1.0, &vertices, &indices,
                );
                let c = m.local_com;
                let i = m.reconstruct_inertia_matrix();
                let cols = [i.x_axis, i.y_axis, i.z_axis];
                (
                    f64::from(m.mass()),
                    Vector3::new(f64::from(c.x), f64::from(c.y), f64::from(c.z)),
                    Matrix3::from_fn(|r, k| f64::from(cols[k][r])),
                )
            }
            // A flat mesh has no volume, so no mass unless the geom gives one (then it
            // is a point mass at the mesh's centre).
            _ => (0.0, Vector3::zeros(), Matrix3::zeros()),
        };
        Ok((
            urdf_rs::Geometry::Mesh {
                filename,
                scale: Some(urdf_rs::Vec3(scale)),
            },
            volume,
            com,
            inertia,
        ))
    }

    /// The body's mass properties: its `<inertial>`, or summed from its geoms.
    fn inertial(
        &self,
        el: &str,
        body: &mjcf_rs::body::Body,
        shapes: &[(&Geom, GeomShape)],
    ) -> Result<urdf_rs::Inertial> {
        use mjcf_rs::compiler::InertiaFromGeom;
        let from_geoms = match self.model.compiler.inertia_from_geom {
            InertiaFromGeom::True => true,
            InertiaFromGeom::False => false,
            InertiaFromGeom::Auto => body.inertial.is_none(),
        };
        if !from_geoms {
            let Some(i) = &body.inertial else {
                return Ok(urdf_rs::Inertial::default());
            };
            let (mut t, has_joints) = (i.inertia.clone(), !body.joints.is_empty());
            if let InertiaSpec::Diagonal(d) = &mut t {
                if i.mass > 0.0 && !has_joints {
                    for v in d.iter_mut() {
                        *v = v.max(POINT_MASS_MOMENT);
                    }
                }
            }
            let [ixx, iyy, izz, ixy, ixz, iyz] = match t {
                InertiaSpec::Diagonal([a, b, c]) => [a, b, c, 0.0, 0.0, 0.0],
                InertiaSpec::Full(f) => f,
            };
            return Ok(urdf_rs::Inertial {
                origin: urdf_pose(&isometry(&i.pose)),
                mass: urdf_rs::Mass { value: i.mass },
                inertia: urdf_rs::Inertia {
                    ixx,
                    ixy,
                    ixz,
                    iyy,
                    iyz,
                    izz,
                },
            });
        }
        // Each geom: mass and inertia about its centre, in the body frame; then the sum
        // about the common centre (parallel axes).
        let mut parts = Vec::with_capacity(shapes.len());
        for (g, s) in shapes {
            let density = g.density.unwrap_or(self.model.compiler.inertia_density);
            let mass = g.mass.unwrap_or(density * s.volume);
            if !mass.is_finite() || mass < 0.0 {
                return Err(err(el, format!("geom mass {mass} must be finite and >= 0")));
            }
            if mass == 0.0 {
                continue;
            }
            let per_density = if s.volume > 0.0 { mass / s.volume } else { 0.0 };
            let r = s.local.rotation.to_rotation_matrix();
            parts.push((
                mass,
                s.local * nalgebra::Point3::from(s.com),
                r.matrix() * (s.unit_inertia * per_density) * r.matrix().transpose(),
            ));
        }
        let total: f64 = parts.iter().map(|p| p.0).sum();
        if total <= 0.0 {
            return Ok(urdf_rs::Inertial::default());
        }
        let com = parts.iter().map(|p| p.1.coords * p.0).sum::<Vector3<f64>>() / total;
        let mut inertia = Matrix3::zeros();
        for (m, c, i) in &parts {
            let d = c.coords - com;
            inertia += i + (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * *m;
        }
        // A body of point masses alone (flat meshes with a mass) gets the smallest moment.
        for k in 0..3 {
            inertia[(k, k)] = inertia[(k, k)].max(POINT_MASS_MOMENT);
        }
        Ok(urdf_rs::Inertial {
            origin: urdf_pose(&Isometry3::translation(com.x, com.y, com.z)),
            mass: urdf_rs::Mass { value: total },
            inertia: urdf_rs::Inertia {
                ixx: inertia[(0, 0)],
                ixy: inertia[(0, 1)],
                ixz: inertia[(0, 2)],
                iyy: inertia[(1, 1)],
                iyz: inertia[(1, 2)],
                izz: inertia[(2, 2)],
            },
        })
    }
}

fn massless_link(name: &str) -> urdf_rs::Link {
    urdf_rs::Link {
        name: name.to_string(),
        inertial: urdf_rs::Inertial::default(),
        visual: Vec::new(),
        collision: Vec::new(),
    }
}

fn fixed_joint(name: &str, parent: &str, child: &str, origin: &Isometry3<f64>) -> urdf_rs::Joint {
    super::urdf::fixed_joint(name, parent, child, urdf_pose(origin))
}

/// `base`, or `base_1`, `base_2`, ... : the first name no link of `robot` has.
fn unique_name(base: &str, robot: &urdf_rs::Robot) -> String {
    let taken = |n: &str| robot.links.iter().any(|l| l.name == n);
    if !taken(base) {
        return base.to_string();
    }
    (1..)
        .map(|k| format!("{base}_{k}"))
        .find(|n| !taken(n))
        .unwrap_or_else(|| base.to_string())
}
