// The scene vertex, shared by the colour pass (scene.wgsl) and the depth camera
// (depth.wgsl): the renderer puts this file in front of each. `VsIn` mirrors
// `SceneVertex` in src/render/mesh.rs.

struct VsIn {
    @location(0) pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    @location(3) kind: u32,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    @location(3) @interpolate(flat) kind: u32,
};

// A world-space vertex to clip space through `view_proj`, its attributes passed on.
fn scene_vertex(v: VsIn, view_proj: mat4x4<f32>) -> VsOut {
    var o: VsOut;
    o.clip = view_proj * vec4<f32>(v.pos, 1.0);
    o.world = v.pos;
    o.normal = v.normal;
    o.color = v.color;
    o.kind = v.kind;
    return o;
}
