#version 330 core
// Ground grid lines.
uniform mat4 u_view_proj;
in vec3 in_position;
in float in_strength;
out float v_strength;

void main() {
    v_strength = in_strength;
    gl_Position = u_view_proj * vec4(in_position, 1.0);
}
