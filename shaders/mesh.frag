#version 330 core
// Review shading: the glTF 2.0 metallic-roughness material (3.9.2) with the
// BRDF of Appendix B, under the review key and fill lights or the file's
// KHR_lights_punctual lights, plus a constant ambient environment; normal,
// occlusion and emissive textures (3.9.3) and the alpha modes (3.9.4).
//
// Defines: HAS_TANGENTS 1 when the vertex shader hands over the TANGENT frame
// (v_tangent, v_bitangent); without it a normal texture gets a frame derived
// from screen-space derivatives of position and UV.
#ifndef HAS_TANGENTS
#define HAS_TANGENTS 0
#endif
// Which material textures the draw has (the renderer defines each 0 or 1): a
// texture the material lacks is compiled out, since software rasterisers such
// as llvmpipe run both sides of a branch, and so every sample, in every fragment.
#ifndef HAS_BASE_TEXTURE
#define HAS_BASE_TEXTURE 1
#endif
#ifndef HAS_MR_TEXTURE
#define HAS_MR_TEXTURE 1
#endif
#ifndef HAS_NORMAL_TEXTURE
#define HAS_NORMAL_TEXTURE 1
#endif
#ifndef HAS_OCCLUSION_TEXTURE
#define HAS_OCCLUSION_TEXTURE 1
#endif
#ifndef HAS_EMISSIVE_TEXTURE
#define HAS_EMISSIVE_TEXTURE 1
#endif
// The same for the rest of the draw's fixed state: POSITIONAL_LIGHTS 0 when
// every light is directional (the review rig), HAS_NORMALS 0 for flat normals
// from the winding (3.7.2.1), UNLIT 1 for KHR_materials_unlit, ALPHA_MASK 1
// for alphaMode MASK (3.9.4; without a discard the rasteriser may test depth
// before shading; compiled in, the alpha mode is still checked).
#ifndef POSITIONAL_LIGHTS
#define POSITIONAL_LIGHTS 1
#endif
#ifndef HAS_NORMALS
#define HAS_NORMALS 1
#endif
#ifndef UNLIT
#define UNLIT 0
#endif
#ifndef ALPHA_MASK
#define ALPHA_MASK 1
#endif

in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv0;
in vec2 v_uv1;
in vec4 v_color;
#if HAS_TANGENTS
in vec3 v_tangent;
in vec3 v_bitangent;
#endif

// One texture of the material (3.9.1 "Texture info"): present, which
// TEXCOORD_n, its KHR_texture_transform (identity without it), and
// MIRRORED_REPEAT per axis (3.8.4), done here on a repeating texture.
struct TextureInfo {
    bool present;
    int texcoord;
    mat3 transform;
    bvec2 mirror;
};
uniform TextureInfo u_base_info;
uniform sampler2D u_base_texture;        // sRGB-encoded RGBA (decoded here)
uniform TextureInfo u_mr_info;
uniform sampler2D u_mr_texture;          // linear: G roughness, B metalness (3.9.2)
uniform TextureInfo u_normal_info;
uniform sampler2D u_normal_texture;      // linear, tangent space (3.9.3)
uniform TextureInfo u_occlusion_info;
uniform sampler2D u_occlusion_texture;   // linear: R occlusion (3.9.3)
uniform TextureInfo u_emissive_info;
uniform sampler2D u_emissive_texture;    // sRGB-encoded

uniform vec4 u_base_color;        // linear RGBA factor
uniform float u_metallic;         // factors (3.9.2), times the texture's B and G
uniform float u_roughness;
uniform float u_normal_scale;     // normalTexture.scale
uniform float u_occlusion_strength;
// emissive (3.9.3): emissiveFactor x KHR_materials_emissive_strength, x the texture
uniform vec3 u_emissive;
uniform float u_lod_bias;         // log2 of the supersampling factor: the image's mip level
uniform int u_alpha_mode;         // 0 OPAQUE, 1 MASK, 2 BLEND
uniform float u_alpha_cutoff;
uniform vec3 u_camera_pos;
uniform bool u_orthographic;      // then the view direction is u_view_dir everywhere
uniform vec3 u_view_dir;          // towards the camera (world space)

// The lights: the review key and fill as two directional lights, or the
// file's KHR_lights_punctual lights, in the extension's units.
#define MAX_LIGHTS 8
uniform int u_light_count;
uniform int u_light_type[MAX_LIGHTS];      // 0 directional, 1 point, 2 spot
uniform vec3 u_light_color[MAX_LIGHTS];    // linear colour x intensity (lx or cd)
uniform vec3 u_light_pos[MAX_LIGHTS];      // world position (point, spot)
uniform vec3 u_light_dir[MAX_LIGHTS];      // direction the light travels (world)
uniform float u_light_range[MAX_LIGHTS];   // 0: no range
uniform vec2 u_light_cone[MAX_LIGHTS];     // spot: angular attenuation scale, offset
// A uniform white environment of this radiance: diffuse c_diff and specular
// (F0 A + B) reflection of it, scaled by the occlusion texture
uniform float u_ambient;
uniform float u_rim;              // review rim light strength (0 under the file's lights)

out vec4 f_color;

const float PI = 3.14159265358979;
const float MIN_ALPHA = 1e-3;     // the GGX alpha of roughness 0 (a point-lit mirror)

vec3 srgb_to_linear(vec3 c) {
    return mix(c / 12.92, pow((c + 0.055) / 1.055, vec3(2.4)), step(0.04045, c));
}

vec2 texcoord(int n) {
    return n == 1 ? v_uv1 : v_uv0;
}

// A texture through its KHR_texture_transform, MIRRORED_REPEAT done here (3.8.4)
vec4 sample_texture(sampler2D tex, TextureInfo info) {
    vec2 uv = (info.transform * vec3(texcoord(info.texcoord), 1.0)).xy;
    vec2 m = 1.0 - abs(fract(uv * 0.5) * 2.0 - 1.0);
    uv = vec2(info.mirror.x ? m.x : uv.x, info.mirror.y ? m.y : uv.y);
    return texture(tex, uv, u_lod_bias);
}

// Appendix B.3.5 "Full BRDF" for one light: diffuse (1 - F) c_diff / pi plus
// specular F D V, with the Trowbridge-Reitz/GGX distribution D (B.3.2), the
// separable Smith joint masking-shadowing visibility V (B.3.2) and Schlick's
// Fresnel F = f0 + (1 - f0)(1 - |V.H|)^5 (B.3.4); times n.l.
vec3 brdf_cos(vec3 n, vec3 v, vec3 l, vec3 c_diff, vec3 f0, float alpha) {
    float nl = dot(n, l);
    if (nl <= 0.0) return vec3(0.0);
    vec3 h = normalize(l + v);
    float nv = dot(n, v), nh = dot(n, h), hl = dot(h, l), hv = dot(h, v);
    float a2 = alpha * alpha;
    float q = nh * nh * (a2 - 1.0) + 1.0;
    float d = nh > 0.0 ? a2 / (PI * q * q) : 0.0;
    float vis = (hl > 0.0 ? 1.0 / (abs(nl) + sqrt(a2 + (1.0 - a2) * nl * nl)) : 0.0)
              * (hv > 0.0 ? 1.0 / (abs(nv) + sqrt(a2 + (1.0 - a2) * nv * nv)) : 0.0);
    float c = 1.0 - abs(hv), c2 = c * c;
    vec3 f = f0 + (1.0 - f0) * (c2 * c2 * c);
    return ((1.0 - f) * c_diff / PI + f * d * vis) * nl;
}

// The lights' reflected radiance. KHR_lights_punctual "Range Property" and
// "Spot" (the recommended falloffs); directional lights are in lux, point and
// spot lights in candela.
vec3 lights(vec3 n, vec3 v, vec3 c_diff, vec3 f0, float alpha) {
    vec3 sum = vec3(0.0);
    for (int i = 0; i < u_light_count; ++i) {
        vec3 l = -u_light_dir[i];
        float att = 1.0;
#if POSITIONAL_LIGHTS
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
#endif
        sum += u_light_color[i] * att * brdf_cos(n, v, l, c_diff, f0, alpha);
    }
    return sum;
}

// The directional albedo of the specular lobe under a uniform environment,
// as f0 * A + B: Karis' analytic fit of the split-sum integral ("Physically
// Based Shading on Mobile", 2014), clamped at 0.
vec2 environment_brdf(float roughness, float nv) {
    vec4 r = roughness * vec4(-1.0, -0.0275, -0.572, 0.022) + vec4(1.0, 0.0425, 1.04, -0.04);
    float a004 = min(r.x * r.x, exp2(-9.28 * nv)) * r.x + r.y;
    return max(vec2(-1.04, 1.04) * a004 + r.zw, 0.0);
}

// The shading normal: the geometric normal, flipped on back faces, and the
// normal texture in its tangent frame (3.9.3).
vec3 shading_normal() {
    // the normal of the front side (3.7.2.1: without NORMAL, flat normals
    // from the winding; the screen-space cross product faces the viewer)
#if HAS_NORMALS
    vec3 ng = normalize(v_normal);
#else
    vec3 ng = normalize(cross(dFdx(v_world), dFdy(v_world))) * (gl_FrontFacing ? 1.0 : -1.0);
#endif
    float side = gl_FrontFacing ? 1.0 : -1.0;   // double-sided: the back lights as a front
    if (HAS_NORMAL_TEXTURE == 0 || !u_normal_info.present) return ng * side;
    vec3 t, b;
    bool ok;
#if HAS_TANGENTS
    t = v_tangent;
    b = v_bitangent;
    ok = dot(t, t) > 0.0 && dot(b, b) > 0.0;
#else
    // dp/du and dp/dv of the texture's own TEXCOORD_n (before its transform,
    // as TANGENT would be), from screen-space derivatives
    vec2 uv = texcoord(u_normal_info.texcoord);
    vec2 du = dFdx(uv), dv = dFdy(uv);
    vec3 px = dFdx(v_world), py = dFdy(v_world);
    float det = du.x * dv.y - dv.x * du.y;
    ok = abs(det) > 0.0;
    vec3 dpdu = (dv.y * px - du.y * py) / det;
    vec3 dpdv = (du.x * py - dv.x * px) / det;
    t = dpdu - ng * dot(ng, dpdu);
    ok = ok && dot(t, t) > 0.0;
    // glTF's v grows down the image, so +Y of the normal texture (up, 3.9.3)
    // is -dp/dv: the handedness of the frame
    b = cross(ng, t) * (dot(cross(ng, t), dpdv) > 0.0 ? -1.0 : 1.0);
#endif
    if (!ok) return ng * side;
    vec3 s = sample_texture(u_normal_texture, u_normal_info).rgb * 2.0 - 1.0;
    s = normalize(s * vec3(u_normal_scale, u_normal_scale, 1.0));   // 3.9.3 scaledNormal
    return normalize(mat3(normalize(t), normalize(b), ng) * s) * side;
}

vec3 shade(vec3 base) {
    vec3 n = shading_normal();
    vec3 v = u_orthographic ? u_view_dir : normalize(u_camera_pos - v_world);
    float metallic = u_metallic, roughness = u_roughness;
    if (HAS_MR_TEXTURE != 0 && u_mr_info.present) {
        vec4 mr = sample_texture(u_mr_texture, u_mr_info);
        roughness *= mr.g;
        metallic *= mr.b;
    }
    metallic = clamp(metallic, 0.0, 1.0);   // animated values may overshoot
    roughness = clamp(roughness, 0.0, 1.0);
    float alpha = max(roughness * roughness, MIN_ALPHA);
    vec3 c_diff = mix(base, vec3(0.0), metallic);   // B.3.5
    vec3 f0 = mix(vec3(0.04), base, metallic);
    vec3 direct = lights(n, v, c_diff, f0, alpha);
    vec2 ab = environment_brdf(roughness, clamp(abs(dot(n, v)), 0.0, 1.0));
    float occlusion = 1.0;
    if (HAS_OCCLUSION_TEXTURE != 0 && u_occlusion_info.present) {   // 3.9.3: indirect light only
        float ao = sample_texture(u_occlusion_texture, u_occlusion_info).r;
        occlusion = 1.0 + u_occlusion_strength * (ao - 1.0);
    }
    vec3 ambient = u_ambient * (c_diff + f0 * ab.x + ab.y) * occlusion;
    float e = 1.0 - max(dot(n, v), 0.0);
    float rim = u_rim * e * e * e;
    return direct + ambient + vec3(rim);
}

void main() {
    vec4 base = u_base_color * v_color;
    if (HAS_BASE_TEXTURE != 0 && u_base_info.present) {
        vec4 t = sample_texture(u_base_texture, u_base_info);
        base *= vec4(srgb_to_linear(t.rgb), t.a);
    }
#if ALPHA_MASK
    if (u_alpha_mode == 1 && base.a < u_alpha_cutoff) discard;
#endif
    vec3 emissive = u_emissive;
    if (HAS_EMISSIVE_TEXTURE != 0 && u_emissive_info.present) {
        emissive *= srgb_to_linear(sample_texture(u_emissive_texture, u_emissive_info).rgb);
    }
#if UNLIT
    vec3 color = base.rgb;
#else
    vec3 color = shade(base.rgb) + emissive;
#endif
    float alpha = u_alpha_mode == 2 ? base.a : 1.0;
    // linear light: the sRGB framebuffer encodes it (after blending)
    f_color = vec4(color, alpha);
}
