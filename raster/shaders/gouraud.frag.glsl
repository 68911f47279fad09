#version 430
// Gouraud shading: interpolated terms of the side of the triangle that faces the viewer.
#include "phong_lighting.glsl"

in vec3 v_position;
in vec3 v_ambient;
in vec3 v_diffuse_front;
in vec3 v_specular_front;
in vec3 v_diffuse_back;
in vec3 v_specular_back;

layout(location = 0) out vec4 out_beauty;
layout(location = 1) out vec4 out_ambient;
layout(location = 2) out vec4 out_diffuse;
layout(location = 3) out vec4 out_specular;
layout(location = 4) out float out_coverage;

void main()
{
    vec3 geometric = faces[gl_PrimitiveID].normal.xyz;  // indexed draw: primitive = face index
    bool front = facing_sign(geometric, normalize(u_camera - v_position)) > 0.0;
    vec3 diffuse = front ? v_diffuse_front : v_diffuse_back;
    vec3 specular = front ? v_specular_front : v_specular_back;
    out_beauty = vec4(v_ambient + diffuse + specular, 1.0);
    out_ambient = vec4(v_ambient, 1.0);
    out_diffuse = vec4(diffuse, 1.0);
    out_specular = vec4(specular, 1.0);
    out_coverage = 1.0;
}
