#version 300 es
// Flat-colour reference shader (bench baseline).
precision highp float;
uniform vec4 u_color;
out vec4 o_color;

void main()
{
    o_color = u_color;
}
