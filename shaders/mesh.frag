#version 330 core
// Review shading: base colour (factor x texture x vertex colour), a key, a
// fill and an ambient light, and the glTF alpha modes (3.9.4).

in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv0;
in vec2 v_uv1;
in vec4 v_color;

uniform vec4 u_base_color;        // linear RGBA factor
uniform bool u_has_texture;
uniform int u_texcoord;           // which TEXCOORD_n the texture uses
uniform sampler2D u_texture;      // sRGB-encoded RGBA8 (decoded here)
uniform float u_lod_bias;         // log2 of the supersampling factor: the image's mip level
uniform mat3 u_uv_transform;      // KHR_texture_transform (identity without it)
uniform bvec2 u_mirror;           // MIRRORED_REPEAT per axis (3.8.4), on a repeating texture
uniform int u_alpha_mode;         // 0 OPAQUE, 1 MASK, 2 BLEND
uniform float u_alpha_cutoff;
uniform bool u_unlit;
uniform bool u_has_normals;
uniform vec3 u_camera_pos;
uniform vec3 u_key_dir;           // direction the light travels (world space)
uniform vec3 u_fill_dir;

out vec4 f_color;

vec3 srgb_to_linear(vec3 c) {
    return mix(c / 12.92, pow((c + 0.055) / 1.055, vec3(2.4)), step(0.04045, c));
}

void main() {
    vec4 base = u_base_color * v_color;
    if (u_has_texture) {
        vec2 uv = (u_uv_transform * vec3(u_texcoord == 1 ? v_uv1 : v_uv0, 1.0)).xy;
        vec2 m = 1.0 - abs(fract(uv * 0.5) * 2.0 - 1.0);
        uv = vec2(u_mirror.x ? m.x : uv.x, u_mirror.y ? m.y : uv.y);
        vec4 t = texture(u_texture, uv, u_lod_bias);
        base *= vec4(srgb_to_linear(t.rgb), t.a);
    }
    if (u_alpha_mode == 1 && base.a < u_alpha_cutoff) discard;
    vec3 n;
    if (u_has_normals) {
        n = normalize(v_normal);
    } else {
        // 3.7.2.1: without normals, flat normals
        n = normalize(cross(dFdx(v_world), dFdy(v_world)));
    }
    if (!gl_FrontFacing) n = -n;   // double-sided faces light from both sides
    vec3 color;
    if (u_unlit) {
        color = base.rgb;
    } else {
        vec3 v = normalize(u_camera_pos - v_world);
        float key = max(dot(n, -u_key_dir), 0.0);
        float fill = max(dot(n, -u_fill_dir), 0.0);
        vec3 h = normalize(-u_key_dir + v);
        float spec = pow(max(dot(n, h), 0.0), 32.0) * 0.15 * key;
        float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * 0.15;
        color = base.rgb * (0.25 + 0.85 * key + 0.3 * fill) + vec3(spec + rim);
    }
    float alpha = u_alpha_mode == 2 ? base.a : 1.0;
    // linear light: the sRGB framebuffer encodes it (after blending)
    f_color = vec4(color, alpha);
}
