// Depth-camera pass: metric depth along the optical axis and the cosine of the angle
// between the view ray and the surface normal, as f32 bits into an Rg32Uint target (integer
// targets render on every backend; float ones need an extension on GL). Depth is
// linear in world space over a triangle, so the interpolated value is exact at every
// pixel centre (no depth-buffer linearisation, no precision loss with range).

struct DepthGlobals {
    view_proj: mat4x4<f32>,
    // xyz: camera position, m.
    eye: vec4<f32>,
    // xyz: unit optical axis (the direction the camera looks).
    forward: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: DepthGlobals;

// VsIn, VsOut and scene_vertex come from vertex.wgsl, put in front of this file.

@vertex
fn vs_depth(v: VsIn) -> VsOut {
    return scene_vertex(v, g.view_proj);
}

@fragment
fn fs_depth(v: VsOut) -> @location(0) vec2<u32> {
    let ray = v.world - g.eye.xyz;
    let z = dot(ray, g.forward.xyz);
    let cos_incidence = abs(dot(normalize(v.normal), normalize(ray)));
    return vec2<u32>(bitcast<u32>(z), bitcast<u32>(cos_incidence));
}
