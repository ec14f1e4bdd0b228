//! Mesh geometry of a URDF: finding the file (relative to the URDF, or `package://`
//! through the configured package roots, `ROS_PACKAGE_PATH` and `AMENT_PREFIX_PATH`,
//! down to the packages of a workspace), reading STL, OBJ or
//! COLLADA with `mesh-loader`, applying `<mesh scale>`, and turning a collision mesh into
//! convex pieces (one hull, or a VHACD decomposition) the simulator can use.

use crate::config::MeshCollision;
use crate::trajectory::{MeshData, TriangleMesh};
use parry3d::math::Vector;
use parry3d::transformation::vhacd::{VHACDParameters, VHACD};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// How deep below a package root a package folder is searched for, as ROS's crawl of
/// `ROS_PACKAGE_PATH` does (a catkin workspace keeps packages at `src/<repository>/<package>`).
pub const PACKAGE_SEARCH_DEPTH: usize = 6;

/// Where mesh files are looked for.
#[derive(Clone, Debug, Default)]
pub struct MeshPaths {
    /// Folder of the URDF file (relative paths start here); `None` for URDF text with no
    /// file (then relative paths start at the working directory).
    pub urdf_dir: Option<PathBuf>,
    /// Package roots searched for `package://NAME/...`, in order: each holds a folder
    /// `NAME`, or is itself that folder (named `NAME`), or holds a package named `NAME`
    /// (a folder with a `package.xml` whose `<name>` is `NAME`) at most
    /// [`PACKAGE_SEARCH_DEPTH`] folders down. The URDF's own folder is never searched
    /// deeper: it is a root for the files beside the URDF, and may be any folder at all.
    pub package_roots: Vec<PathBuf>,
}

/// The packages found below each package root searched so far, `(name, folder)` in
/// search order: one search per root for all of a URDF's meshes.
pub type PackagesBelow = HashMap<PathBuf, Vec<(String, PathBuf)>>;

impl MeshPaths {
    /// The configured roots, then `ROS_PACKAGE_PATH` (colon separated), then the `share`
    /// folder of every `AMENT_PREFIX_PATH` prefix (ROS 2), then the URDF's own folder
    /// (pybullet's data writes `package://meshes/...` next to the URDF).
    pub fn new(urdf_dir: Option<PathBuf>, configured: &[String]) -> Self {
        let mut package_roots: Vec<PathBuf> = configured.iter().map(PathBuf::from).collect();
        let listed = |var: &str| -> Vec<PathBuf> {
            std::env::var_os(var).map_or_else(Vec::new, |v| {
                std::env::split_paths(&v)
                    .filter(|p| !p.as_os_str().is_empty())
                    .collect()
            })
        };
        package_roots.extend(listed("ROS_PACKAGE_PATH"));
        package_roots.extend(
            listed("AMENT_PREFIX_PATH")
                .into_iter()
                .map(|prefix| prefix.join("share")),
        );
        if let Some(d) = &urdf_dir {
            package_roots.push(d.clone());
        }
        MeshPaths {
            urdf_dir,
            package_roots,
        }
    }

    /// The file a URDF `filename` names; `Err` says where it was looked for.
    pub fn resolve(&self, filename: &str) -> Result<PathBuf, String> {
        self.resolve_with(filename, &mut PackagesBelow::new())
    }

    /// [`MeshPaths::resolve`], keeping the package searches of the roots in `below`.
    pub fn resolve_with(
        &self,
        filename: &str,
        below: &mut PackagesBelow,
    ) -> Result<PathBuf, String> {
        if let Some(rest) = filename.strip_prefix("package://") {
            let (package, inner) = rest.split_once('/').ok_or_else(|| {
                format!("`{filename}` names no file inside the package (package://NAME/PATH)")
            })?;
            // Roots in order, as ROS searches them: the first one where the file is found wins.
            for root in &self.package_roots {
                let inside = root.join(package).join(inner);
                if inside.is_file() {
                    return Ok(inside);
                }
                if root.file_name().is_some_and(|n| n == package) && root.join(inner).is_file() {
                    return Ok(root.join(inner));
                }
                if self.urdf_dir.as_ref() == Some(root) {
                    continue;
                }
                let packages = below.entry(root.clone()).or_insert_with(|| {
                    let mut found = Vec::new();
                    let mut seen = std::collections::HashSet::new();
                    find_packages(root, PACKAGE_SEARCH_DEPTH, &mut seen, &mut found);
                    found
                });
                for (name, folder) in packages.iter() {
                    if name == package && folder.join(inner).is_file() {
                        return Ok(folder.join(inner));
                    }
                }
            }
            let roots: Vec<String> = self
                .package_roots
                .iter()
                .map(|p| p.display().to_string())
                .collect();
            return Err(format!(
                "package `{package}` file `{inner}` not found under the package roots {roots:?} (set robot.package_paths, ROS_PACKAGE_PATH or AMENT_PREFIX_PATH)"
            ));
        }
        let plain = filename.strip_prefix("file://").unwrap_or(filename);
        let path = Path::new(plain);
        let full = match (&self.urdf_dir, path.is_absolute()) {
            (Some(dir), false) => dir.join(path),
            _ => path.to_path_buf(),
        };
        if full.is_file() {
            Ok(full)
        } else {
            Err(format!("file `{}` does not exist", full.display()))
        }
    }
}

/// Add the packages at or below `dir` (at most `depth` folders down) to `found`, in
/// name order: a folder with a `package.xml` is a package (named by its `<name>`, else
/// by the folder) and is not searched further, since packages do not nest. Skipped, as
/// the ROS build tools skip them: hidden folders and those marked `CATKIN_IGNORE`,
/// `COLCON_IGNORE` or `AMENT_IGNORE`; and, as backup tools do, cache folders marked
/// `CACHEDIR.TAG` (Cargo's `target/`). `seen` holds the folders visited (canonical), so
/// a link back up the tree is followed once.
fn find_packages(
    dir: &Path,
    depth: usize,
    seen: &mut std::collections::HashSet<PathBuf>,
    found: &mut Vec<(String, PathBuf)>,
) {
    let markers = [
        "CATKIN_IGNORE",
        "COLCON_IGNORE",
        "AMENT_IGNORE",
        "CACHEDIR.TAG",
    ];
    if markers.iter().any(|marker| dir.join(marker).exists()) {
        return;
    }
    if !seen.insert(dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf())) {
        return;
    }
    let manifest = dir.join("package.xml");
    if manifest.is_file() {
        let name = std::fs::read_to_string(&manifest)
            .ok()
            .and_then(|text| package_name(&text))
            .or_else(|| dir.file_name().map(|n| n.to_string_lossy().into_owned()));
        if let Some(name) = name {
            found.push((name, dir.to_path_buf()));
        }
        return;
    }
    if depth == 0 {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut folders: Vec<PathBuf> = entries
        .flatten()
        .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    folders.sort();
    for folder in folders {
        find_packages(&folder, depth - 1, seen, found);
    }
}

/// The `<name>` of a `package.xml` (its first `<name>` element outside comments).
fn package_name(text: &str) -> Option<String> {
    let mut rest = text;
    let mut plain = String::new();
    while let Some(start) = rest.find("<!--") {
        plain.push_str(&rest[..start]);
        rest = rest[start..]
            .find("-->")
            .map_or("", |end| &rest[start + end + 3..]);
    }
    plain.push_str(rest);
    let open = plain.find("<name>")? + "<name>".len();
    let close = plain[open..].find("</name>")? + open;
    let name = plain[open..close].trim();
    (!name.is_empty()).then(|| name.to_string())
}

/// A mesh file as read: triangles in the file's units (URDF says metres) and the first
/// diffuse colour its materials give, if any.
#[derive(Clone, Debug)]
pub struct LoadedMesh {
    pub mesh: TriangleMesh,
    pub color: Option<[f32; 3]>,
}

/// Read one mesh file (format by its extension or contents); all its meshes are merged.
pub fn read_mesh(path: &Path) -> Result<LoadedMesh, String> {
    // The mesh reader panics on some malformed COLLADA files (found by fuzzing, in
    // mesh-loader 0.1.13's collada module): such a file is an error like any other.
    let loaded =
        std::panic::catch_unwind(|| mesh_loader::Loader::default().load(path)).map_err(|_| {
            format!(
                "cannot read mesh `{}`: the mesh reader failed on it (a malformed file)",
                path.display()
            )
        })?;
    let scene = loaded.map_err(|e| {
        format!(
            "cannot read mesh `{}`: {}",
            path.display(),
            crate::error::one_line(&e.to_string())
        )
    })?;
    let mut mesh = TriangleMesh::default();
    for m in &scene.meshes {
        let base = mesh.vertices.len() as u32;
        let n = m.vertices.len() as u32;
        if m.faces.iter().flatten().any(|&i| i >= n) {
            return Err(format!(
                "mesh `{}`: a face indexes past its {n} vertices",
                path.display()
            ));
        }
        mesh.vertices.extend_from_slice(&m.vertices);
        mesh.triangles.extend(
            m.faces
                .iter()
                .map(|f| [f[0] + base, f[1] + base, f[2] + base]),
        );
    }
    if mesh.triangles.is_empty() {
        return Err(format!("mesh `{}` has no triangles", path.display()));
    }
    if mesh.vertices.iter().flatten().any(|v| !v.is_finite()) {
        return Err(format!("mesh `{}` has a non-finite vertex", path.display()));
    }
    // The COLLADA reader applies `<unit>` and the node transforms but not `<up_axis>`.
    match collada_up_axis(path)?.as_deref() {
        None | Some("Z_UP") => {}
        // A quarter turn about x takes y up to z up.
        Some("Y_UP") => {
            for v in &mut mesh.vertices {
                *v = [v[0], -v[2], v[1]];
            }
        }
        Some(other) => {
            return Err(format!(
                "mesh `{}`: <up_axis> {other} is not read (Z_UP and Y_UP are): export it Z-up",
                path.display()
            ))
        }
    }
    let color = scene
        .materials
        .iter()
        .find_map(|m| m.color.diffuse)
        .map(|c| [c[0], c[1], c[2]]);
    Ok(LoadedMesh { mesh, color })
}

/// The `<up_axis>` of a COLLADA file (`None` for other formats, or when it has none).
fn collada_up_axis(path: &Path) -> Result<Option<String>, String> {
    let is_dae = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("dae"));
    if !is_dae {
        return Ok(None);
    }
    // Bytes, not text: the mesh reader takes encodings other than UTF-8 (and such a file
    // is read as it is, Z up).
    let bytes =
        std::fs::read(path).map_err(|e| format!("cannot read mesh `{}`: {e}", path.display()))?;
    let find = |hay: &[u8], needle: &[u8]| hay.windows(needle.len()).position(|w| w == needle);
    Ok(find(&bytes, b"<up_axis>").and_then(|start| {
        let rest = &bytes[start + b"<up_axis>".len()..];
        find(rest, b"</up_axis>")
            .map(|end| String::from_utf8_lossy(&rest[..end]).trim().to_string())
    }))
}

/// `mesh` with every vertex scaled per axis (a negative factor mirrors, so the winding
/// flips to keep the triangles facing out).
pub fn scaled(mesh: &TriangleMesh, scale: [f32; 3]) -> TriangleMesh {
    let mirrored = scale[0] * scale[1] * scale[2] < 0.0;
    TriangleMesh {
        vertices: mesh
            .vertices
            .iter()
            .map(|v| [v[0] * scale[0], v[1] * scale[1], v[2] * scale[2]])
            .collect(),
        triangles: mesh
            .triangles
            .iter()
            .map(|t| if mirrored { [t[0], t[2], t[1]] } else { *t })
            .collect(),
    }
}

/// Loads each mesh file once per robot (visual and collision often share one), and each
/// collision mesh's convex pieces once per (file, scale).
#[derive(Default)]
pub struct MeshCache {
    packages: PackagesBelow,
    files: HashMap<PathBuf, LoadedMesh>,
    convex: HashMap<(PathBuf, [u32; 3]), Vec<MeshData>>,
}

impl MeshCache {
    /// The mesh `filename` names, scaled; `Err` is one line naming the file.
    pub fn load(
        &mut self,
        paths: &MeshPaths,
        filename: &str,
        scale: [f32; 3],
    ) -> Result<(PathBuf, TriangleMesh, Option<[f32; 3]>), String> {
        let path = paths.resolve_with(filename, &mut self.packages)?;
        let loaded = match self.files.get(&path) {
            Some(l) => l,
            None => {
                let l = read_mesh(&path)?;
                self.files.entry(path.clone()).or_insert(l)
            }
        };
        let mesh = if scale == [1.0; 3] {
            loaded.mesh.clone()
        } else {
            scaled(&loaded.mesh, scale)
        };
        Ok((path, mesh, loaded.color))
    }

    /// The convex pieces of the collision mesh at `path` (already `scale`d in `mesh`).
    pub fn convex_pieces(
        &mut self,
        path: &Path,
        scale: [f32; 3],
        mesh: &TriangleMesh,
        mode: MeshCollision,
    ) -> Result<Vec<MeshData>, String> {
        let key = (path.to_path_buf(), scale.map(f32::to_bits));
        if let Some(p) = self.convex.get(&key) {
            return Ok(p.clone());
        }
        let pieces =
            convex_pieces(mesh, mode).map_err(|why| format!("mesh `{}`: {why}", path.display()))?;
        self.convex.insert(key, pieces.clone());
        Ok(pieces)
    }
}

/// Split a collision mesh into convex meshes: its hull, or a VHACD decomposition.
pub fn convex_pieces(mesh: &TriangleMesh, mode: MeshCollision) -> Result<Vec<MeshData>, String> {
    let points: Vec<Vector> = mesh
        .vertices
        .iter()
        .map(|v| Vector::new(v[0], v[1], v[2]))
        .collect();
    let hulls: Vec<(Vec<Vector>, Vec<[u32; 3]>)> = match mode {
        MeshCollision::ConvexHull => vec![parry3d::transformation::try_convex_hull(&points)
            .map_err(|e| format!("no convex hull: {e:?}"))?],
        MeshCollision::ConvexDecomposition => {
            let vhacd =
                VHACD::decompose(&VHACDParameters::default(), &points, &mesh.triangles, false);
            // Hulls of the voxel parts (the exact variant needs a primitive map and panics
            // without one).
            vhacd.compute_convex_hulls(1)
        }
    };
    let pieces: Vec<MeshData> = hulls
        .into_iter()
        .filter(|(v, t)| v.len() >= 4 && !t.is_empty())
        .map(|(v, t)| {
            MeshData::new(TriangleMesh {
                vertices: v.iter().map(|p| [p.x, p.y, p.z]).collect(),
                triangles: t,
            })
        })
        .collect();
    if pieces.is_empty() {
        return Err("is flat or degenerate: no convex volume to collide with".into());
    }
    Ok(pieces)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regression_a_y_up_collada_mesh_is_turned_z_up_not_read_lying_down() {
        let fixture = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/toy7_description/meshes/flange.dae");
        let z_up = read_mesh(&fixture).expect("Z_UP fixture");
        let text = std::fs::read_to_string(&fixture).expect("fixture");
        let dir = tempfile::tempdir().expect("tmp");
        let write = |axis: &str| {
            let p = dir.path().join(format!("{axis}.dae"));
            let edited = text.replace(
                "<up_axis>Z_UP</up_axis>",
                &format!("<up_axis>{axis}</up_axis>"),
            );
            std::fs::write(&p, edited).expect("write");
            p
        };
        let y_up = read_mesh(&write("Y_UP")).expect("Y_UP");
        // The same vertices, what was y now z: read as Z_UP they are (x, y, z), so the
        // Y_UP reading of the same numbers is (x, -z, y).
        assert_eq!(y_up.mesh.vertices.len(), z_up.mesh.vertices.len());
        for (y, z) in y_up.mesh.vertices.iter().zip(&z_up.mesh.vertices) {
            assert_eq!(*y, [z[0], -z[2], z[1]]);
        }
        let e = read_mesh(&write("X_UP")).expect_err("X_UP").to_string();
        assert!(e.contains("X_UP") && e.contains("export it Z-up"), "{e}");
    }

    fn cube() -> TriangleMesh {
        let mut vertices = Vec::new();
        for i in 0..8u32 {
            vertices.push([
                if i & 1 == 0 { -0.5 } else { 0.5 },
                if i & 2 == 0 { -0.5 } else { 0.5 },
                if i & 4 == 0 { -0.5 } else { 0.5 },
            ]);
        }
        // Two triangles per face, wound outwards.
        #[rustfmt::skip]
        let triangles = vec![
            [0, 2, 1], [1, 2, 3], // -z
            [4, 5, 6], [5, 7, 6], // +z
            [0, 1, 4], [1, 5, 4], // -y
            [2, 6, 3], [3, 6, 7], // +y
            [0, 4, 2], [2, 4, 6], // -x
            [1, 3, 5], [3, 7, 5], // +x
        ];
        TriangleMesh {
            vertices,
            triangles,
        }
    }

    #[test]
    fn scale_applies_per_axis_and_mirroring_flips_winding() {
        let s = scaled(&cube(), [2.0, 1.0, -1.0]);
        assert_eq!(s.vertices[7], [1.0, 0.5, -0.5]);
        assert_eq!(s.triangles[0], [0, 1, 2]);
    }

    #[test]
    fn hull_of_a_cube_keeps_its_corners() {
        let pieces = convex_pieces(&cube(), MeshCollision::ConvexHull).expect("hull");
        assert_eq!(pieces.len(), 1);
        assert_eq!(pieces[0].vertices.len(), 8);
    }

    #[test]
    fn flat_mesh_is_an_error() {
        let flat = TriangleMesh {
            vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            triangles: vec![[0, 1, 2]],
        };
        assert!(convex_pieces(&flat, MeshCollision::ConvexHull).is_err());
    }

    #[test]
    fn package_paths_resolve_inside_or_as_the_package() {
        let dir = tempfile::tempdir().expect("tmp");
        let pkg = dir.path().join("my_robot");
        std::fs::create_dir_all(pkg.join("meshes")).expect("mkdir");
        std::fs::write(pkg.join("meshes/a.stl"), b"x").expect("write");
        let root = MeshPaths {
            urdf_dir: None,
            package_roots: vec![dir.path().to_path_buf()],
        };
        assert_eq!(
            root.resolve("package://my_robot/meshes/a.stl")
                .expect("found"),
            pkg.join("meshes/a.stl")
        );
        let itself = MeshPaths {
            urdf_dir: None,
            package_roots: vec![pkg.clone()],
        };
        assert!(itself.resolve("package://my_robot/meshes/a.stl").is_ok());
        let err = itself
            .resolve("package://other/meshes/a.stl")
            .expect_err("missing");
        assert!(err.contains("package `other`"), "{err}");
        let rel = MeshPaths {
            urdf_dir: Some(pkg.clone()),
            package_roots: vec![],
        };
        assert_eq!(
            rel.resolve("meshes/a.stl").expect("rel"),
            pkg.join("meshes/a.stl")
        );
        assert!(rel.resolve("meshes/b.stl").is_err());
    }

    #[test]
    fn regression_a_package_deep_in_a_workspace_is_found_as_ros_finds_it() {
        // `ROS_PACKAGE_PATH=~/catkin_ws/src` names a workspace whose packages lie a
        // repository down, in folders not always named after the package: only roots
        // that held the package folder itself used to be searched.
        let ws = tempfile::tempdir().expect("tmp");
        let write = |path: &str, text: &str| {
            let p = ws.path().join(path);
            std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
            std::fs::write(p, text).expect("write");
        };
        let manifest = |name: &str| {
            format!("<?xml version=\"1.0\"?>\n<!-- <name>not_this</name> -->\n<package format=\"2\">\n  <name> {name} </name>\n</package>\n")
        };
        write(
            "src/kr_repo/kr_support/package.xml",
            &manifest("kr50_support"),
        );
        write("src/kr_repo/kr_support/meshes/link_1.stl", "x");
        // An ignored copy and a hidden one come first by name and must not win.
        write("src/a_old/CATKIN_IGNORE", "");
        write(
            "src/a_old/kr_support/package.xml",
            &manifest("kr50_support"),
        );
        write("src/a_old/kr_support/meshes/link_1.stl", "old");
        write(
            "src/.cache/kr_support/package.xml",
            &manifest("kr50_support"),
        );
        write("src/.cache/kr_support/meshes/link_1.stl", "hidden");
        let paths = MeshPaths {
            urdf_dir: None,
            package_roots: vec![ws.path().join("src")],
        };
        assert_eq!(
            paths
                .resolve("package://kr50_support/meshes/link_1.stl")
                .expect("found a repository down"),
            ws.path().join("src/kr_repo/kr_support/meshes/link_1.stl")
        );
        // A commented-out name is not the package's.
        assert!(paths
            .resolve("package://not_this/meshes/link_1.stl")
            .is_err());
        // Packages do not nest, and the search stops at its depth.
        write(
            "src/kr_repo/kr_support/inner/package.xml",
            &manifest("inner_pkg"),
        );
        write("src/kr_repo/kr_support/inner/m.stl", "x");
        let deep =
            (0..=PACKAGE_SEARCH_DEPTH).fold(String::from("deep"), |p, i| format!("{p}/d{i}"));
        write(&format!("{deep}/p/package.xml"), &manifest("too_deep"));
        write(&format!("{deep}/p/m.stl"), "x");
        let fresh = MeshPaths {
            urdf_dir: None,
            package_roots: vec![ws.path().to_path_buf()],
        };
        assert!(fresh.resolve("package://inner_pkg/m.stl").is_err());
        assert!(fresh.resolve("package://too_deep/m.stl").is_err());
        assert!(fresh
            .resolve("package://kr50_support/meshes/link_1.stl")
            .is_ok());
        // A marker in the package's own folder hides it too, and a cache folder
        // (Cargo's target/) is not searched; a link back up the tree ends the search.
        write(
            "src/b_marked/kr_support/package.xml",
            &manifest("marked_pkg"),
        );
        write("src/b_marked/kr_support/COLCON_IGNORE", "");
        write("src/b_marked/kr_support/m.stl", "x");
        write(
            "src/target/CACHEDIR.TAG",
            "Signature: 8a477f597d28d172789f06886806bc55",
        );
        write("src/target/cached/package.xml", &manifest("cached_pkg"));
        write("src/target/cached/m.stl", "x");
        #[cfg(unix)]
        std::os::unix::fs::symlink(ws.path(), ws.path().join("src/loop")).expect("link");
        let marked = MeshPaths {
            urdf_dir: None,
            package_roots: vec![ws.path().join("src")],
        };
        assert!(marked.resolve("package://marked_pkg/m.stl").is_err());
        assert!(marked.resolve("package://cached_pkg/m.stl").is_err());
        assert!(marked
            .resolve("package://kr50_support/meshes/link_1.stl")
            .is_ok());
        // Root order decides, deep or not: the workspace before a later share folder.
        write("share/kr50_support/meshes/link_1.stl", "share");
        let both = MeshPaths {
            urdf_dir: None,
            package_roots: vec![ws.path().join("src"), ws.path().join("share")],
        };
        let first = both
            .resolve("package://kr50_support/meshes/link_1.stl")
            .expect("found");
        assert_eq!(std::fs::read(first).expect("read"), b"x");
    }

    #[test]
    fn package_names_skip_comments_and_blank_names() {
        assert_eq!(
            package_name("<package><name>a_b</name></package>"),
            Some("a_b".into())
        );
        assert_eq!(
            package_name("<!-- <name>x</name> --><package><name>y</name></package>"),
            Some("y".into())
        );
        assert_eq!(package_name("<package><name>  </name></package>"), None);
        assert_eq!(package_name("<package><!-- unclosed"), None);
    }
}
