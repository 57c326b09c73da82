#version 300 es
// Full-viewport triangle from gl_VertexID (no attributes); v_uv.y = 0 at the top row.
precision highp float;
out vec2 v_uv;

void main()
{
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    v_uv = vec2(p.x, 1.0 - p.y);
    gl_Position = vec4(2.0 * p - 1.0, 0.0, 1.0);
}
