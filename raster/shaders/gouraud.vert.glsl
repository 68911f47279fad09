#version 430
// Gouraud shading: the equation at every vertex, each term interpolated across the triangle.
// The draw is indexed, so gl_VertexID is the global vertex index (the area-light stream id).
// Which side of a shared vertex is seen depends on the triangle, so both are computed here:
// with the vertex normal and with its negation; the fragment shader picks one per triangle,
// as the ray tracer flips the normal of a triangle that faces away from the viewer.
#include "phong_lighting.glsl"

in vec4 in_clip;       // clip-space position, computed in float64 by raster/gl.py
in vec3 in_position;   // world space
in vec3 in_normal;     // unit vertex normal
in uint in_material;

out vec3 v_position;
out vec3 v_ambient;
out vec3 v_diffuse_front;
out vec3 v_specular_front;
out vec3 v_diffuse_back;
out vec3 v_specular_back;
out vec3 v_cue;

void main()
{
    gl_Position = in_clip;
    v_position = in_position;
    vec3 to_viewer = normalize(u_camera - in_position);
    Material m = materials[in_material];
    uint id = uint(gl_VertexID);
    shade(in_position, in_normal, to_viewer, m, id, v_ambient, v_diffuse_front, v_specular_front, v_cue);
    vec3 same_ambient, same_cue;  // neither depends on the normal's side
    shade(in_position, -in_normal, to_viewer, m, id, same_ambient, v_diffuse_back, v_specular_back, same_cue);
}
