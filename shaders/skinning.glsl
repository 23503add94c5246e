// Morph targets, then linear blend skinning (glTF 2.0 3.7.2.2, 3.7.3).
// The same code serves transform feedback (deform.vert) and drawing (mesh.vert).
//
// Defines (injected by the loader):
//   INFLUENCE_SETS  0 = rigid mesh (u_node_world), else JOINTS_n/WEIGHTS_n sets (1..4)
//   MORPH_TARGETS   number of morph targets (0 = none)
//   MORPH_NORMALS   1 when the morph texture holds normal deltas too
//   HAS_NORMALS     1 when the primitive has NORMAL
//   HAS_TANGENTS    1 to deform TANGENT too (drawing a normal texture; needs
//                   HAS_NORMALS): deform() then also sets deformed_tangent and
//                   deformed_bitangent, world-space surface directions
//   MORPH_TANGENTS  1 when the morph texture holds TANGENT deltas too
//   SKINNING_DQS    0 = linear blend skinning (skin_lbs); 1 = a dual-quaternion
//                   blend (skin_dqs in shaders/dqs.glsl, the maths of
//                   animbake/skin/dqs.py) -- the one switch between skinning
//                   methods, same inputs/outputs. Under 1 the joint texture
//                   holds dual quaternions and scale parts instead (same 2-D
//                   layout, 6 texels per joint; see dqs.glsl).
//
// Joint texture (RGBA32F, 2-D so 20,000+ joints fit the GL's size limit):
// joint j owns texels x = 6 * (j % JOINTS_PER_ROW) + 0..5 of row
// y = j / JOINTS_PER_ROW. Texels 0-2 hold rows 0-2 of the 3x4 matrix
// jointWorld_j * inverseBind_j; texels 3-5 the rows of its inverse-transpose
// 3x3 (for normals). Packed by animbake/gl/gpu_mesh.py JointTexture.
// Morph texture (RGBA32F, MORPH_TEX_WIDTH wide): delta a of target t for
// vertex v is texel (t * V + v) * MORPH_ATTRS + a, row-major; a = 0 position,
// then the normal (MORPH_NORMALS), then the tangent (MORPH_TANGENTS).

#define MORPH_TEX_WIDTH 4096
#define JOINTS_PER_ROW 64  // must match animbake/gl/gpu_mesh.py
#ifndef SKINNING_DQS
#define SKINNING_DQS 0
#endif
#ifndef HAS_TANGENTS
#define HAS_TANGENTS 0
#endif
#ifndef MORPH_TANGENTS
#define MORPH_TANGENTS 0
#endif
#define MORPH_TANGENT_ATTR (1 + MORPH_NORMALS)
#define MORPH_ATTRS (1 + MORPH_NORMALS + MORPH_TANGENTS)

in vec3 in_position;
#if HAS_NORMALS
in vec3 in_normal;
#endif
#if HAS_TANGENTS
// 3.7.2.1: XYZ the tangent, W (+1 or -1) the handedness of the bitangent
in vec4 in_tangent;
// Tangent and bitangent (cross(normal, tangent) * w, 3.7.2.1) as deform()
// leaves them: bind-pose (morphed) on entry to the skinning, world space after.
// Surface directions, so they transform by the linear part of the skinning
// matrix (unlike the normal's inverse transpose), which keeps the frame right
// under mirroring and non-uniform scale.
vec3 deformed_tangent, deformed_bitangent;
#endif

#if INFLUENCE_SETS > 0
uniform sampler2D u_joints;
in uvec4 in_joints0;
in vec4 in_weights0;
#if INFLUENCE_SETS > 1
in uvec4 in_joints1;
in vec4 in_weights1;
#endif
#if INFLUENCE_SETS > 2
in uvec4 in_joints2;
in vec4 in_weights2;
#endif
#if INFLUENCE_SETS > 3
in uvec4 in_joints3;
in vec4 in_weights3;
#endif
#else
uniform mat4 u_node_world;
uniform mat3 u_node_normal;
#endif

#if MORPH_TARGETS > 0
uniform sampler2D u_morph;
uniform float u_morph_weights[MORPH_TARGETS];
uniform int u_vertex_count;

vec3 morph_delta(int t, int attr) {
    int idx = (t * u_vertex_count + gl_VertexID) * MORPH_ATTRS + attr;
    return texelFetch(u_morph, ivec2(idx % MORPH_TEX_WIDTH, idx / MORPH_TEX_WIDTH), 0).xyz;
}
#endif

#if INFLUENCE_SETS > 0
void add_joint(uint j, float w, inout vec4 r0, inout vec4 r1, inout vec4 r2,
               inout vec3 n0, inout vec3 n1, inout vec3 n2) {
    if (w == 0.0) return;
    int x = 6 * (int(j) % JOINTS_PER_ROW), y = int(j) / JOINTS_PER_ROW;
    r0 += w * texelFetch(u_joints, ivec2(x, y), 0);
    r1 += w * texelFetch(u_joints, ivec2(x + 1, y), 0);
    r2 += w * texelFetch(u_joints, ivec2(x + 2, y), 0);
    n0 += w * texelFetch(u_joints, ivec2(x + 3, y), 0).xyz;
    n1 += w * texelFetch(u_joints, ivec2(x + 4, y), 0).xyz;
    n2 += w * texelFetch(u_joints, ivec2(x + 5, y), 0).xyz;
}

void add_set(uvec4 j, vec4 w, inout vec4 r0, inout vec4 r1, inout vec4 r2,
             inout vec3 n0, inout vec3 n1, inout vec3 n2) {
    add_joint(j.x, w.x, r0, r1, r2, n0, n1, n2);
    add_joint(j.y, w.y, r0, r1, r2, n0, n1, n2);
    add_joint(j.z, w.z, r0, r1, r2, n0, n1, n2);
    add_joint(j.w, w.w, r0, r1, r2, n0, n1, n2);
}
#endif

#if INFLUENCE_SETS > 0
// Linear blend skinning (3.7.3): blend the weighted 3x4 rows, then apply.
void skin_lbs(vec3 p, vec3 n, out vec3 world_pos, out vec3 world_normal) {
    vec4 r0 = vec4(0.0), r1 = vec4(0.0), r2 = vec4(0.0);
    vec3 n0 = vec3(0.0), n1 = vec3(0.0), n2 = vec3(0.0);
    add_set(in_joints0, in_weights0, r0, r1, r2, n0, n1, n2);
#if INFLUENCE_SETS > 1
    add_set(in_joints1, in_weights1, r0, r1, r2, n0, n1, n2);
#endif
#if INFLUENCE_SETS > 2
    add_set(in_joints2, in_weights2, r0, r1, r2, n0, n1, n2);
#endif
#if INFLUENCE_SETS > 3
    add_set(in_joints3, in_weights3, r0, r1, r2, n0, n1, n2);
#endif
    vec4 ph = vec4(p, 1.0);
    world_pos = vec3(dot(r0, ph), dot(r1, ph), dot(r2, ph));
    world_normal = vec3(dot(n0, n), dot(n1, n), dot(n2, n));
#if HAS_TANGENTS
    mat3 lin = transpose(mat3(r0.xyz, r1.xyz, r2.xyz));  // rows r0..r2
    deformed_tangent = lin * deformed_tangent;
    deformed_bitangent = lin * deformed_bitangent;
#endif
}
#endif

#if SKINNING_DQS && INFLUENCE_SETS > 0
// Dual-quaternion skinning: defined in shaders/dqs.glsl, which every shader
// including this file includes right after it.
void skin_dqs(vec3 p, vec3 n, out vec3 world_pos, out vec3 world_normal);
#endif

// World-space position and (unnormalised) normal of this vertex.
void deform(out vec3 world_pos, out vec3 world_normal) {
    vec3 p = in_position;
#if HAS_NORMALS
    vec3 n = in_normal;
#else
    vec3 n = vec3(0.0, 0.0, 1.0);
#endif
#if HAS_TANGENTS
    vec3 tg = in_tangent.xyz;
#endif
#if MORPH_TARGETS > 0
    for (int t = 0; t < MORPH_TARGETS; ++t) {
        float w = u_morph_weights[t];
        if (w != 0.0) {
            p += w * morph_delta(t, 0);
#if MORPH_NORMALS
            n += w * morph_delta(t, 1);
#endif
#if HAS_TANGENTS && MORPH_TANGENTS
            tg += w * morph_delta(t, MORPH_TANGENT_ATTR);
#endif
        }
    }
#endif
#if HAS_TANGENTS
    deformed_tangent = tg;
    deformed_bitangent = cross(n, tg) * in_tangent.w;
#endif
#if INFLUENCE_SETS > 0
#if SKINNING_DQS
    skin_dqs(p, n, world_pos, world_normal);
#else
    skin_lbs(p, n, world_pos, world_normal);
#endif
#else
    world_pos = (u_node_world * vec4(p, 1.0)).xyz;
    world_normal = u_node_normal * n;
#if HAS_TANGENTS
    deformed_tangent = mat3(u_node_world) * deformed_tangent;
    deformed_bitangent = mat3(u_node_world) * deformed_bitangent;
#endif
#endif
}
