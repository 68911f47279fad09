#version 430
// Phong shading: positions and normals interpolated, the equation evaluated per fragment.
in vec4 in_clip;       // clip-space position, computed in float64 by raster/gl.py
in vec3 in_position;   // world space
in vec3 in_normal;     // unit vertex normal

out vec3 v_position;
out vec3 v_normal;

void main()
{
    gl_Position = in_clip;
    v_position = in_position;
    v_normal = in_normal;
}
