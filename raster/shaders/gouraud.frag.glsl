#version 430
// Gouraud shading: interpolated terms of the side of the triangle that faces the viewer.
#include "phong_lighting.glsl"

in vec3 v_position;
in vec3 v_ambient;
in vec3 v_diffuse_front;
in vec3 v_specular_front;
in vec3 v_diffuse_back;
in vec3 v_specular_back;
in vec3 v_cue;

#include "aov_outputs.glsl"

void main()
{
    vec3 geometric = faces[gl_PrimitiveID].normal.xyz;  // indexed draw: primitive = face index
    bool front = facing_sign(geometric, normalize(u_camera - v_position)) > 0.0;
    vec3 diffuse = front ? v_diffuse_front : v_diffuse_back;
    vec3 specular = front ? v_specular_front : v_specular_back;
    write_terms(v_ambient, diffuse, specular, v_cue);
}
