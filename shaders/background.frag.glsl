#version 300 es
// The camera image, copied as stored (already sRGB-encoded).
precision highp float;
uniform sampler2D u_image;
in vec2 v_uv;
out vec4 o_color;

void main()
{
    o_color = vec4(texture(u_image, v_uv).rgb, 1.0);
}
