#version 430
// Flat shading: the triangle's one value, written to every layer.
flat in vec3 v_ambient;
flat in vec3 v_diffuse;
flat in vec3 v_specular;

layout(location = 0) out vec4 out_beauty;
layout(location = 1) out vec4 out_ambient;
layout(location = 2) out vec4 out_diffuse;
layout(location = 3) out vec4 out_specular;
layout(location = 4) out float out_coverage;

void main()
{
    out_beauty = vec4(v_ambient + v_diffuse + v_specular, 1.0);
    out_ambient = vec4(v_ambient, 1.0);
    out_diffuse = vec4(v_diffuse, 1.0);
    out_specular = vec4(v_specular, 1.0);
    out_coverage = 1.0;
}
