// Scene shader: a shadow-map depth pass from the key light, then lit shading of the
// bodies, a grid on the ground, flat-coloured axis triads, and a faint "x-ray" copy of
// the triads where something hides them. All colours are linear; the target is sRGB.

struct Globals {
    view_proj: mat4x4<f32>,
    light_view_proj: mat4x4<f32>,
    // xyz: camera position, m.
    eye: vec4<f32>,
    // xyz: unit vector towards the key light.
    light_dir: vec4<f32>,
    // x: shadow texel size (uv), y: depth bias, z: normal offset (m), w: PCF spacing (texels).
    shadow: vec4<f32>,
    // xy: ground centre, z: radius where the ground starts to fade, w: where it is gone.
    ground: vec4<f32>,
    // rgb: background colour.
    sky: vec4<f32>,
    // x: shadow taps per side.
    quality: vec4<f32>,
    // xy: the part of the shadow map drawn this frame (its top-left corner), as a
    // fraction of the map; light_view_proj maps it onto -1..1.
    shadow_window: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;
@group(0) @binding(1) var shadow_map: texture_depth_2d;
@group(0) @binding(2) var shadow_sampler: sampler_comparison;

// VsIn, VsOut and scene_vertex come from vertex.wgsl, put in front of this file.

@vertex
fn vs_shadow(v: VsIn) -> @builtin(position) vec4<f32> {
    return g.light_view_proj * vec4<f32>(v.pos, 1.0);
}

@vertex
fn vs_main(v: VsIn) -> VsOut {
    return scene_vertex(v, g.view_proj);
}

// Fraction of the key light reaching `p` (1 = lit): a square of bilinear comparison
// taps (percentage-closer filtering) a few texels wide, for soft edges. Only the
// casters' window of the map was drawn (see ShadowWindow in globals.rs).
fn key_visibility(p: vec3<f32>, n: vec3<f32>) -> f32 {
    let lit = g.light_view_proj * vec4<f32>(p + n * g.shadow.z, 1.0);
    let ndc = lit.xyz / lit.w;
    let window_uv = vec2<f32>(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
    // Outside the casters' window nothing stands between the point and the light.
    if (any(window_uv < vec2<f32>(0.0)) || any(window_uv > vec2<f32>(1.0)) || ndc.z > 1.0) {
        return 1.0;
    }
    let uv = window_uv * g.shadow_window.xy;
    let depth = ndc.z - g.shadow.y;
    let step = g.shadow.x * g.shadow.w;
    let taps = i32(g.quality.x);
    let centre = vec2<f32>(f32(taps - 1) * 0.5);
    var sum = 0.0;
    for (var i = 0; i < taps; i++) {
        for (var j = 0; j < taps; j++) {
            let o = (vec2<f32>(f32(i), f32(j)) - centre) * step;
            sum += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + o, depth);
        }
    }
    return sum / f32(taps * taps);
}

// Anti-aliased grid lines: 1 on a line, 0 between. `spacing` in m, `width` in pixels.
fn grid_line(p: vec2<f32>, spacing: f32, width: f32) -> f32 {
    let q = p / spacing;
    let d = abs(fract(q - 0.5) - 0.5) / max(fwidth(q), vec2<f32>(1e-6));
    return 1.0 - clamp(min(d.x, d.y) - width * 0.5 + 0.5, 0.0, 1.0);
}

@fragment
fn fs_main(v: VsOut) -> @location(0) vec4<f32> {
    // Derivatives first, while control flow is still uniform.
    let minor = grid_line(v.world.xy, 0.25, 1.0);
    let major = grid_line(v.world.xy, 1.0, 1.6);
    let axis_d = abs(v.world.xy) / max(fwidth(v.world.xy), vec2<f32>(1e-6));
    let axis_x = 1.0 - clamp(axis_d.y - 1.0, 0.0, 1.0); // the x axis: y = 0
    let axis_y = 1.0 - clamp(axis_d.x - 1.0, 0.0, 1.0);

    if (v.kind == 1u) {
        return vec4<f32>(v.color, 1.0);
    }

    let n = normalize(v.normal);
    let l = g.light_dir.xyz;
    let view = normalize(g.eye.xyz - v.world);
    var albedo = v.color;
    var spec_strength = 0.25;
    var shininess = 48.0;

    if (v.kind == 2u) {
        var c = albedo;
        c = mix(c, c * 0.72, minor * 0.6);
        c = mix(c, c * 0.55, major);
        // World axes on the ground: x reddish, y greenish, through the robot base.
        c = mix(c, vec3<f32>(0.55, 0.12, 0.10), axis_x * 0.8);
        c = mix(c, vec3<f32>(0.12, 0.45, 0.12), axis_y * 0.8);
        albedo = c;
        spec_strength = 0.03;
        shininess = 8.0;
    }

    let vis = key_visibility(v.world, n);
    let ndl = max(dot(n, l), 0.0);
    let h = normalize(l + view);
    let spec = spec_strength * pow(max(dot(n, h), 0.0), shininess) * step(0.0, dot(n, l));
    // Sky/ground hemisphere ambient plus a weak fill from the camera side.
    let hemi = mix(vec3<f32>(0.16, 0.15, 0.14), vec3<f32>(0.34, 0.37, 0.42), n.z * 0.5 + 0.5);
    let fill_dir = normalize(vec3<f32>(-l.x, -l.y, 0.35));
    let fill = 0.18 * max(dot(n, fill_dir), 0.0);
    let key = vec3<f32>(1.0, 0.96, 0.90) * 1.05;
    var color = albedo * (hemi + fill + key * ndl * vis) + key * spec * vis;

    if (v.kind == 2u) {
        // Fade the far ground into the background so it has no visible edge.
        let r = length(v.world.xy - g.ground.xy);
        let fade = smoothstep(g.ground.z, g.ground.w, r);
        color = mix(color, g.sky.rgb, fade);
    }
    return vec4<f32>(color, 1.0);
}

// The triads again, only where something in front hides them: faint, so the target
// inside the brick stays readable.
@fragment
fn fs_xray(v: VsOut) -> @location(0) vec4<f32> {
    return vec4<f32>(v.color, 0.35);
}
