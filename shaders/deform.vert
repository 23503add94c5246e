#version 330 core
// Transform feedback: the deformed vertex, captured in the original vertex order.
#include "skinning.glsl"
#include "dqs.glsl"

out vec3 v_position;
out vec3 v_normal;

void main() {
    vec3 p, n;
    deform(p, n);
    v_position = p;
    float len = length(n);
    v_normal = len > 0.0 ? n / len : n;
}
