// Dual-quaternion skinning (Kavan et al. 2007): skin_dqs(), called by deform()
// in skinning.glsl when SKINNING_DQS is 1; include this file right after
// skinning.glsl. Same maths as animbake/skin/dqs.py: per joint, the skinning
// matrix is split into a symmetric scale/shear S (applied first) and a rigid
// part, stored as a unit dual quaternion.
//
// Joint texture under SKINNING_DQS (RGBA32F): the same 2-D layout as for LBS
// (joint j owns texels x = 6 * (j % JOINTS_PER_ROW) + 0..5 of row
// y = j / JOINTS_PER_ROW), holding, packed by
// animbake/gl/gpu_mesh.py dqs_joint_texture_data:
//   0: real quaternion (x, y, z, w)     1: dual quaternion
//   2: S00 S01 S02 S11    3: S12 S22 N00 N01    4: N02 N11 N12 N22
// with N = S^-T (symmetric). Texel 5 is unused.
#if SKINNING_DQS && INFLUENCE_SETS > 0

vec4 dqs_pivot;        // real quaternion of the most-weighted influence
vec4 dqs_real, dqs_dual;
mat3 dqs_s, dqs_n;

void dqs_add(uint j, float w) {
    if (w == 0.0) return;
    int x = 6 * (int(j) % JOINTS_PER_ROW), y = int(j) / JOINTS_PER_ROW;
    vec4 qr = texelFetch(u_joints, ivec2(x, y), 0);
    vec4 qd = texelFetch(u_joints, ivec2(x + 1, y), 0);
    float sw = dot(qr, dqs_pivot) < 0.0 ? -w : w;   // same hemisphere as the pivot
    dqs_real += sw * qr;
    dqs_dual += sw * qd;
    vec4 a = texelFetch(u_joints, ivec2(x + 2, y), 0);
    vec4 b = texelFetch(u_joints, ivec2(x + 3, y), 0);
    vec4 c = texelFetch(u_joints, ivec2(x + 4, y), 0);
    // column-major constructors; S and N are symmetric
    dqs_s += w * mat3(a.x, a.y, a.z,  a.y, a.w, b.x,  a.z, b.x, b.y);
    dqs_n += w * mat3(b.z, b.w, c.x,  b.w, c.y, c.z,  c.x, c.z, c.w);
}

void dqs_add_set(uvec4 j, vec4 w) {
    dqs_add(j.x, w.x);
    dqs_add(j.y, w.y);
    dqs_add(j.z, w.z);
    dqs_add(j.w, w.w);
}

void dqs_pick(uvec4 j, vec4 w, inout float best, inout uint bj) {
    if (w.x > best) { best = w.x; bj = j.x; }
    if (w.y > best) { best = w.y; bj = j.y; }
    if (w.z > best) { best = w.z; bj = j.z; }
    if (w.w > best) { best = w.w; bj = j.w; }
}

vec3 dqs_rotate(vec4 q, vec3 v) {
    return v + 2.0 * cross(q.xyz, cross(q.xyz, v) + q.w * v);
}

void skin_dqs(vec3 p, vec3 n, out vec3 world_pos, out vec3 world_normal) {
    float best = -1.0;
    uint bj = in_joints0.x;
    dqs_pick(in_joints0, in_weights0, best, bj);
#if INFLUENCE_SETS > 1
    dqs_pick(in_joints1, in_weights1, best, bj);
#endif
#if INFLUENCE_SETS > 2
    dqs_pick(in_joints2, in_weights2, best, bj);
#endif
#if INFLUENCE_SETS > 3
    dqs_pick(in_joints3, in_weights3, best, bj);
#endif
    dqs_pivot = texelFetch(u_joints, ivec2(6 * (int(bj) % JOINTS_PER_ROW),
                                           int(bj) / JOINTS_PER_ROW), 0);
    dqs_real = vec4(0.0);
    dqs_dual = vec4(0.0);
    dqs_s = mat3(0.0);
    dqs_n = mat3(0.0);
    dqs_add_set(in_joints0, in_weights0);
#if INFLUENCE_SETS > 1
    dqs_add_set(in_joints1, in_weights1);
#endif
#if INFLUENCE_SETS > 2
    dqs_add_set(in_joints2, in_weights2);
#endif
#if INFLUENCE_SETS > 3
    dqs_add_set(in_joints3, in_weights3);
#endif
    float len = length(dqs_real);
    if (len > 0.0) {
        dqs_real /= len;
        dqs_dual /= len;
    }
    vec3 t = 2.0 * (dqs_real.w * dqs_dual.xyz - dqs_dual.w * dqs_real.xyz
                    + cross(dqs_real.xyz, dqs_dual.xyz));
    world_pos = dqs_rotate(dqs_real, dqs_s * p) + t;
    world_normal = dqs_rotate(dqs_real, dqs_n * n);
#if HAS_TANGENTS
    // surface directions: the scale/shear, then the rotation (no translation)
    deformed_tangent = dqs_rotate(dqs_real, dqs_s * deformed_tangent);
    deformed_bitangent = dqs_rotate(dqs_real, dqs_s * deformed_bitangent);
#endif
}
#endif
