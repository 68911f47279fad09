#version 430
// Gouraud shading: the equation at every vertex, each term interpolated across the triangle
// (perspective-correct, or in the image plane: see interpolation_weight in phong_lighting.glsl).
// The draw is indexed, so gl_VertexID is the global vertex index (the area-light stream id).
// Which side of a shared vertex is seen depends on the triangle, so both are computed here:
// with the vertex normal and with its negation; the fragment shader picks one per triangle,
// as the ray tracer flips the normal of a triangle that faces away from the viewer.
#include "phong_lighting.glsl"

in vec4 in_clip;       // clip-space position, computed in float64 by raster/gl.py
in vec3 in_position;   // world space
in vec3 in_normal;     // unit vertex normal
in uint in_material;

out vec3 v_position;   // times v_weight: it picks the side and places the fragment depth cue
out float v_weight;
out vec3 v_ambient;    // every term times v_weight
out vec3 v_diffuse_front;
out vec3 v_specular_front;
out vec3 v_beauty_front;
out vec3 v_diffuse_back;
out vec3 v_specular_back;
out vec3 v_beauty_back;
out vec3 v_cue;

void main()
{
    gl_Position = in_clip;
    defer_depth_cue = u_depth_cue_fragment;  // depth_cue_at = "fragment": the fragment stage cues
    vec3 to_viewer = lobe_viewer(normalize(u_camera - in_position));
    Material m = materials[in_material];
    uint id = uint(gl_VertexID);
    vec3 ambient, diffuse_front, specular_front, cue, diffuse_back, specular_back, same_ambient, same_cue;
    shade(in_position, in_normal, to_viewer, m, id, ambient, diffuse_front, specular_front, cue);
    // neither the ambient nor the depth cue term depends on the normal's side
    shade(in_position, -in_normal, to_viewer, m, id, same_ambient, diffuse_back, specular_back, same_cue);
    float w = interpolation_weight(in_clip);
    v_weight = w;
    v_position = in_position * w;
    v_ambient = ambient * w;
    v_diffuse_front = diffuse_front * w;
    v_specular_front = specular_front * w;
    v_beauty_front = vertex_beauty(ambient, diffuse_front, specular_front, cue) * w;
    v_diffuse_back = diffuse_back * w;
    v_specular_back = specular_back * w;
    v_beauty_back = vertex_beauty(ambient, diffuse_back, specular_back, cue) * w;
    v_cue = cue * w;
}
