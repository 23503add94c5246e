#version 330 core
// Draw a deformed mesh: skinning in the vertex shader, then view-projection.
#include "skinning.glsl"
#include "dqs.glsl"

uniform mat4 u_view_proj;

#if TEXCOORDS > 0
in vec2 in_texcoord0;
#endif
#if TEXCOORDS > 1
in vec2 in_texcoord1;
#endif
#if HAS_COLORS
in vec4 in_color;
#endif

out vec3 v_world;
out vec3 v_normal;
out vec2 v_uv0;
out vec2 v_uv1;
out vec4 v_color;
#if HAS_TANGENTS
out vec3 v_tangent;
out vec3 v_bitangent;
#endif

void main() {
    vec3 p, n;
    deform(p, n);
    v_world = p;
    v_normal = n;
#if HAS_TANGENTS
    v_tangent = deformed_tangent;
    v_bitangent = deformed_bitangent;
#endif
#if TEXCOORDS > 0
    v_uv0 = in_texcoord0;
#else
    v_uv0 = vec2(0.0);
#endif
#if TEXCOORDS > 1
    v_uv1 = in_texcoord1;
#else
    v_uv1 = v_uv0;
#endif
#if HAS_COLORS
    v_color = in_color;
#else
    v_color = vec4(1.0);
#endif
    gl_Position = u_view_proj * vec4(p, 1.0);
}
