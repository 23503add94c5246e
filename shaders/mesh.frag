#version 330 core
// Review shading: base colour (factor x texture x vertex colour), a key, a
// fill and an ambient light (or the file's KHR_lights_punctual lights),
// emissive, and the glTF alpha modes (3.9.4).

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
// emissive (3.9.3): emissiveFactor x KHR_materials_emissive_strength, x the texture
uniform vec3 u_emissive;
uniform bool u_has_emissive_texture;
uniform sampler2D u_emissive_texture;   // sRGB-encoded
uniform int u_emissive_texcoord;
uniform mat3 u_emissive_uv_transform;
uniform bvec2 u_emissive_mirror;
// KHR_lights_punctual: with u_light_count > 0 the file's lights replace the
// review lights (--lights file); Lambert diffuse in the extension's units
#define MAX_LIGHTS 8
uniform int u_light_count;
uniform int u_light_type[MAX_LIGHTS];      // 0 directional, 1 point, 2 spot
uniform vec3 u_light_color[MAX_LIGHTS];    // linear colour x intensity (lx or cd)
uniform vec3 u_light_pos[MAX_LIGHTS];      // world position (point, spot)
uniform vec3 u_light_dir[MAX_LIGHTS];      // direction the light travels (world)
uniform float u_light_range[MAX_LIGHTS];   // 0: no range
uniform vec2 u_light_cone[MAX_LIGHTS];     // spot: angular attenuation scale, offset
uniform float u_light_ambient;             // fraction of the base colour

out vec4 f_color;

const float PI = 3.14159265358979;

vec3 srgb_to_linear(vec3 c) {
    return mix(c / 12.92, pow((c + 0.055) / 1.055, vec3(2.4)), step(0.04045, c));
}

// A texture through its KHR_texture_transform, MIRRORED_REPEAT done here (3.8.4)
vec4 sample_texture(sampler2D tex, int texcoord, mat3 transform, bvec2 mirror) {
    vec2 uv = (transform * vec3(texcoord == 1 ? v_uv1 : v_uv0, 1.0)).xy;
    vec2 m = 1.0 - abs(fract(uv * 0.5) * 2.0 - 1.0);
    uv = vec2(mirror.x ? m.x : uv.x, mirror.y ? m.y : uv.y);
    return texture(tex, uv, u_lod_bias);
}

// KHR_lights_punctual, "Range Property" and "Spot" (the recommended falloffs)
vec3 punctual(vec3 n, vec3 albedo) {
    vec3 sum = vec3(0.0);
    for (int i = 0; i < u_light_count; ++i) {
        vec3 l = -u_light_dir[i];
        float att = 1.0;
        if (u_light_type[i] != 0) {
            vec3 d = u_light_pos[i] - v_world;
            float dist2 = max(dot(d, d), 1e-12);
            float dist = sqrt(dist2);
            l = d / dist;
            att = 1.0 / dist2;
            if (u_light_range[i] > 0.0) {
                att *= clamp(1.0 - pow(dist / u_light_range[i], 4.0), 0.0, 1.0);
            }
            if (u_light_type[i] == 2) {
                float cd = dot(u_light_dir[i], -l);
                float a = clamp(cd * u_light_cone[i].x + u_light_cone[i].y, 0.0, 1.0);
                att *= a * a;
            }
        }
        sum += albedo / PI * u_light_color[i] * att * max(dot(n, l), 0.0);
    }
    return sum;
}

void main() {
    vec4 base = u_base_color * v_color;
    if (u_has_texture) {
        vec4 t = sample_texture(u_texture, u_texcoord, u_uv_transform, u_mirror);
        base *= vec4(srgb_to_linear(t.rgb), t.a);
    }
    vec3 emissive = u_emissive;
    if (u_has_emissive_texture) {
        emissive *= srgb_to_linear(sample_texture(u_emissive_texture, u_emissive_texcoord,
                                                  u_emissive_uv_transform,
                                                  u_emissive_mirror).rgb);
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
    } else if (u_light_count > 0) {
        color = base.rgb * u_light_ambient + punctual(n, base.rgb) + emissive;
    } else {
        vec3 v = normalize(u_camera_pos - v_world);
        float key = max(dot(n, -u_key_dir), 0.0);
        float fill = max(dot(n, -u_fill_dir), 0.0);
        vec3 h = normalize(-u_key_dir + v);
        float spec = pow(max(dot(n, h), 0.0), 32.0) * 0.15 * key;
        float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * 0.15;
        color = base.rgb * (0.25 + 0.85 * key + 0.3 * fill) + vec3(spec + rim) + emissive;
    }
    float alpha = u_alpha_mode == 2 ? base.a : 1.0;
    // linear light: the sRGB framebuffer encodes it (after blending)
    f_color = vec4(color, alpha);
}
