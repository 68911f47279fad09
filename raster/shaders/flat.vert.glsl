#version 430
// Flat shading: one evaluation per triangle, at its centroid with its face normal. Vertices are
// unshared (a non-indexed draw of 3 vertices per face), so gl_VertexID / 3 is the face index,
// the random-stream id of the area-light samples. All three vertices compute the same value and
// the "flat" qualifier passes one of them on unchanged.
#include "phong_lighting.glsl"

in vec4 in_clip;  // clip-space position, computed in float64 by raster/gl.py

flat out vec3 v_ambient;
flat out vec3 v_diffuse;
flat out vec3 v_specular;
flat out vec3 v_cue;

void main()
{
    gl_Position = in_clip;
    uint tri = uint(gl_VertexID) / 3u;
    Face face = faces[tri];
    vec3 centre = face.centre.xyz;
    vec3 to_viewer = normalize(u_camera - centre);
    vec3 normal = face.normal.xyz * facing_sign(face.normal.xyz, to_viewer);
    shade(centre, normal, to_viewer, materials[face.info.x], tri, v_ambient, v_diffuse, v_specular, v_cue);
}
