#version 330 core
uniform vec4 u_color;
in float v_strength;
out vec4 f_color;

void main() {
    f_color = vec4(u_color.rgb, u_color.a * v_strength);
}
