// Caption overlay: glyph quads sampled texel-exact from the font atlas, and solid
// quads (uv.x < 0) for the panel behind the text and the inset's frame.

@group(0) @binding(0) var font: texture_2d<f32>;

struct VsIn {
    @location(0) pos: vec2<f32>,
    @location(1) uv: vec2<f32>,
    @location(2) color: vec4<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) color: vec4<f32>,
};

@vertex
fn vs_text(v: VsIn) -> VsOut {
    var o: VsOut;
    o.clip = vec4<f32>(v.pos, 0.0, 1.0);
    o.uv = v.uv;
    o.color = v.color;
    return o;
}

// The inset's backdrop: a solid quad at the far plane that also resets the depth
// buffer under it, so the close-up is drawn over the main view as onto a fresh image.
@vertex
fn vs_backdrop(v: VsIn) -> VsOut {
    var o: VsOut;
    o.clip = vec4<f32>(v.pos, 1.0, 1.0);
    o.uv = v.uv;
    o.color = v.color;
    return o;
}

@fragment
fn fs_text(v: VsOut) -> @location(0) vec4<f32> {
    if (v.uv.x < 0.0) {
        return v.color;
    }
    let size = vec2<i32>(textureDimensions(font));
    let t = clamp(vec2<i32>(floor(v.uv)), vec2<i32>(0), size - vec2<i32>(1));
    let ink = textureLoad(font, t, 0).r;
    return vec4<f32>(v.color.rgb, v.color.a * ink);
}
