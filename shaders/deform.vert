#version 330 core
// Transform feedback: the deformed vertex, captured in the original vertex order.
#include "skinning.glsl"
#include "dqs.glsl"

// CAPTURE_NORMALS 0: capture positions only (half the read-back)
out vec3 v_position;
#if CAPTURE_NORMALS
out vec3 v_normal;
#endif

void main() {
    vec3 p, n;
    deform(p, n);
    v_position = p;
#if CAPTURE_NORMALS
    float len = length(n);
    v_normal = len > 0.0 ? n / len : n;
#endif
}
