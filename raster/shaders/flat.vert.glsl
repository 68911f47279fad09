#version 430
// Flat shading: one evaluation per triangle. Vertices are unshared (a non-indexed draw of 3
// vertices per face), so gl_VertexID / 3 is the face index. [raster] flat = "centroid": every
// vertex computes the triangle's value at its centroid with its face normal (stream id = face
// index); "provoking": each vertex computes its own colour with its own normal (stream id = its
// vertex index) and GL's last-vertex convention passes the third one on. The "flat" qualifier
// passes one value on unchanged. "fragment" (three.js's flatShading): nothing is lit here, the
// fragment shader lights every pixel with the face normal at the interpolated position.
#include "phong_lighting.glsl"

uniform bool u_flat_provoking;
uniform bool u_flat_fragment;

in vec4 in_clip;        // clip-space position, computed in float64 by raster/gl.py
in vec3 in_position;    // world space (provoking, fragment, and the fragment depth cue)
in vec3 in_normal;      // unit vertex normal (provoking only)
in uint in_vertex;      // the vertex's index in the geometry (provoking only)

flat out vec3 v_beauty;
flat out vec3 v_ambient;
flat out vec3 v_diffuse;
flat out vec3 v_specular;
flat out vec3 v_cue;
out vec3 v_position;    // times v_weight (see interpolation_weight): the fragment's point
out float v_weight;

void main()
{
    gl_Position = in_clip;
    float w = interpolation_weight(in_clip);
    v_weight = w;
    v_position = in_position * w;
    if (u_flat_fragment) {
        return;
    }
    uint tri = uint(gl_VertexID) / 3u;
    Face face = faces[tri];
    vec3 point = u_flat_provoking ? in_position : face.centre.xyz;
    vec3 normal = u_flat_provoking ? in_normal : face.normal.xyz;
    uint id = u_flat_provoking ? in_vertex : tri;
    vec3 toward_eye = normalize(u_camera - point);
    normal *= facing_sign(face.normal.xyz, toward_eye);
    defer_depth_cue = u_depth_cue_fragment;
    shade(point, normal, lobe_viewer(toward_eye), materials[face.info.x], id, v_ambient, v_diffuse, v_specular,
          v_cue);
    v_beauty = vertex_beauty(v_ambient, v_diffuse, v_specular, v_cue);
}
