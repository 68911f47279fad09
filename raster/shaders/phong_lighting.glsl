// phong_lighting.glsl — the Phong equation and light sampling of shadecheck in GLSL, included by
// every shading mode (flat, gouraud, phong). Each function mirrors one numpy function line for
// line, with the same names and the same order of operations, so that a difference between the
// gl engine and the ray tracer is a difference in WHERE the equation is evaluated, never in WHAT:
//
//   hash_u32            shading/sampling.py      hash_u32
//   uniform01           shading/sampling.py      uniform        ("uniform" is a GLSL keyword)
//   lattice_2d          shading/sampling.py      lattice_2d     (one point k, float64 as in numpy)
//   stratified_2d       shading/sampling.py      stratified_2d  (one point k of one id)
//   attenuation_factor  shading/illumination.py  attenuation_factor
//   viewer_distance     shading/illumination.py  viewer_distance
//   ambient_term        shading/illumination.py  ambient_term
//   n_dot_l             shading/illumination.py  n_dot_l
//   direct_terms        shading/illumination.py  direct_terms   (one point, one light sample)
//   reflection_cosine   shading/illumination.py  reflection_cosine   (Phong's R.V)
//   half_vector_cosine  shading/illumination.py  half_vector_cosine  (Blinn-Phong's N.H)
//   depth_cue_factor    shading/illumination.py  depth_cue_factor
//   apply_depth_cue     shading/illumination.py  apply_depth_cue
//   diffuse_reflectance  shading/illumination.py  diffuse_reflectance  (diffuse = "kd-over-pi")
//   ambient_reflectance  shading/illumination.py  ambient_reflectance  (ambient = "kd-over-pi")
//   specular_normalization  shading/illumination.py  specular_normalization  ((n + 2) / (8 pi))
//   view_half_cosine     shading/illumination.py  view_half_cosine     (Fresnel's V.H)
//   fresnel_reflectance  shading/illumination.py  fresnel_reflectance  (schlick, schlick-sg)
//   highlight_weight     shading/illumination.py  highlight_weight     (normalization, N.L factor)
//   inverse_power_factor  shading/illumination.py  inverse_power_factor  (falloff = "inverse-power")
//   range_window         shading/illumination.py  range_window         (a point light's range)
//   linear_range_factor  shading/illumination.py  linear_range_factor  (falloff = "linear-range")
//   bounded_exponent     shading/illumination.py  bounded_exponent     (exponent_floor, exponent_cap)
//   clamped_color        shading/illumination.py  clamped_color        (clamp_terms)
//   light_falloff        shading/illumination.py  light_falloff        (the falloff convention)
//   smoothstep_curve     shading/illumination.py  smoothstep_curve     (GLSL's smoothstep, spelled out)
//   smoothstep_depth_cue_factor  shading/illumination.py  smoothstep_depth_cue_factor
//   view_depth           shading/illumination.py  view_depth           (depth_cue_distance = "view-depth")
//   depth_cue_weight     shading/shade.py         Shader.depth_cue_weight
//   fragment_depth_cue   raster/software.py       fragment_depth_cue   (depth_cue_at = "fragment")
//   unit_vector         shading/lights.py        _unit
//   point_light_sample  shading/lights.py        PointLights.sample        (one light of the batch)
//   directional_sample  shading/lights.py        DirectionalLights.sample  (one light of the batch)
//   area_light_sample   shading/lights.py        AreaLightSampler.sample_points + .sample (sample k)
//   shade               shading/shade.py         Shader.shade without a Visibility (local
//                                                illumination, no shadow rays)
//
// The lights arrive exactly as shading.lights.light_samplers() builds them (same selection,
// same order: point lights, directional lights, then each area light), packed by raster/gl.py.

// ---- scene-wide inputs (set by raster/gl.py) ----------------------------------------------
uniform vec3 u_camera;        // camera position, world space
uniform vec3 u_ambient;       // Ia
uniform bool u_ambient_on;    // plan.ambient
uniform bool u_specular_on;   // plan.specular (False: every ks is zero, the term is skipped)
uniform float u_min_distance; // MIN_DISTANCE_FRACTION * geometry.extent
uniform uint u_seed;          // scene.render.seed & 0xFFFFFFFF
uniform int u_point_count;
uniform int u_directional_count;
uniform int u_area_count;
uniform bool u_infinite_viewer; // [raster] viewer = "infinite": the highlight's V is -forward everywhere
uniform vec3 u_forward;         // the camera's forward direction
uniform bool u_clamp_vertex;    // [raster] clamp = "vertex": vertex colours clamped to [0, 1] (beauty only)
uniform bool u_clamp_fragment;  // [raster] clamp = "fragment": the colour clamped at every pixel (beauty only)
uniform int u_clamp_terms;      // clamp_terms: 0 sum, 1 separate-specular, 2 ambient-diffuse
uniform bool u_lit_front_only;      // [raster] lit_sides = "front": normals never turned toward the viewer
uniform bool u_screen_interpolation;  // [raster] interpolation = "screen": linear in the image plane
uniform bool u_fixed_area_samples;    // [raster] area_sampling = "fixed": the unshifted lattice everywhere
uniform int u_depth_cue_mode;    // 0 off (plan.depth_cue is None), 1 linear, 2 exponential, 3 exponential2
uniform vec3 u_depth_cue_color;
// float64, the scene's numbers as numpy holds them: numpy rounds far − near once, so near and far a
// float32 apart (or closer) keep their span instead of 0 (0/0 at d = near)
uniform double u_depth_cue_near;
uniform double u_depth_cue_far;
uniform float u_depth_cue_density;
// The equation conventions of real pipelines (scenes/conventions.py; Shader's HighlightForm and flags).
uniform bool u_specular_cosine;       // specular_cosine = "n-dot-l"
uniform bool u_specular_normalized;   // specular_normalization = "normalized"
uniform int u_fresnel;                // fresnel: 0 none, 1 schlick, 2 schlick-sg
uniform bool u_diffuse_over_pi;       // diffuse = "kd-over-pi"
uniform bool u_ambient_from_kd;       // ambient = "kd-over-pi"
uniform bool u_inverse_power;         // falloff = "inverse-power"
uniform bool u_depth_cue_smoothstep;  // depth_cue_curve = "smoothstep" on a linear depth cue
uniform bool u_depth_cue_view_depth;  // depth_cue_distance = "view-depth"
uniform bool u_depth_cue_fragment;    // depth_cue_at = "fragment" (gouraud; flat per triangle)
uniform bool u_specular_ungated;      // specular_gate = "none": the highlight not gated by N.L (Babylon.js)
uniform float u_exponent_floor;       // exponent_floor: 0 (none) or 1
uniform float u_exponent_cap;         // exponent_cap: 0 (none) or 128
uniform bool u_linear_range;          // falloff = "linear-range": max(0, 1 - d/range) instead of range_window
// Set by a vertex stage under depth_cue_at = "fragment": shade() leaves the terms un-cued, the
// fragment stage cues the interpolated colour (Shader.shade's depth_cue=False). Per invocation.
bool defer_depth_cue = false;

// attenuation.xyz = (c0, c1, c2); attenuation.w = 1 where d is the distance to the viewer
// PointLight.position.w = the light's range (0: none)
struct PointLight { vec4 position; vec4 intensity; vec4 attenuation; };
struct DirectionalLight { vec4 to_light; vec4 intensity; vec4 attenuation; };  // to_light = -direction
struct AreaLight {
    vec4 corner; vec4 edge1; vec4 edge2;
    vec4 normal;      // .xyz unit normal (edge1 x edge2), .w = area / samples
    vec4 radiance; vec4 attenuation;
    uvec4 info;       // .x samples, .y random stream STREAM_AREA_LIGHT + 2 * scene light index
};
struct Material { vec4 ka; vec4 kd; vec4 ks; vec4 shininess; };  // shininess.x = n, .y = 1 for Blinn-Phong
struct Face {
    vec4 normal;      // geometry.face_normals (oriented with the vertex normals)
    vec4 centre;      // the centroid ("centroid" is a GLSL keyword): flat shading evaluates here
    uvec4 info;       // .x material index, .y 1 where the face is smooth
};

layout(std430, binding = 0) readonly buffer PointLights { PointLight point_lights[]; };
layout(std430, binding = 1) readonly buffer DirectionalLights { DirectionalLight directional_lights[]; };
layout(std430, binding = 2) readonly buffer AreaLights { AreaLight area_lights[]; };
layout(std430, binding = 3) readonly buffer Materials { Material materials[]; };
layout(std430, binding = 4) readonly buffer Faces { Face faces[]; };

// ---- shading/sampling.py -------------------------------------------------------------------
const double GOLDEN = 0.6180339887498949LF;  // sampling.GOLDEN

uint hash_u32(uint x)
{
    x = x ^ (x >> 16u);
    x = x * 0x7FEB352Du;
    x = x ^ (x >> 15u);
    x = x * 0x846CA68Bu;
    return x ^ (x >> 16u);
}

double uniform01(uint seed, uint stream, uint index)
{
    uint key = hash_u32(seed ^ hash_u32(stream));
    uint h = hash_u32(index ^ key);
    return double(h >> 8u) * (1.0LF / 16777216.0LF);
}

dvec2 lattice_2d(uint k, uint count)
{
    // float64 like numpy, so that the wrap mod(lattice + shift, 1) below decides exactly alike
    return dvec2((double(k) + 0.5LF) / double(count), fract(double(k) * GOLDEN));
}

vec2 stratified_2d(uint k, uint count, uint seed, uint stream, uint id)
{
    dvec2 shift = dvec2(uniform01(seed, stream, id), uniform01(seed, stream + 1u, id));
    return vec2(fract(lattice_2d(k, count) + shift));  // np.mod(x, 1.0) for x >= 0
}

// ---- shading/illumination.py ---------------------------------------------------------------
float attenuation_factor(float distance, vec3 coefficients, float min_distance)
{
    float d = max(distance, min_distance);
    vec3 c = coefficients;
    // c1*d and c2*d^2 are skipped when zero, as in numpy (there so that d = inf stays finite)
    float denom = c.x + (c.y > 0.0 ? c.y * d : 0.0) + (c.z > 0.0 ? c.z * d * d : 0.0);
    // stop at the smallest normal float32 (numpy's _TINY): c2 = 1e-40 must not give 1/0 = inf
    return 1.0 / max(denom, 1.17549435e-38);
}

float viewer_distance(vec3 point, vec3 eye)
{
    // float64 like numpy's, then rounded to float32
    dvec3 d = dvec3(point) - dvec3(eye);
    return float(sqrt(d.x * d.x + d.y * d.y + d.z * d.z));
}

vec3 ambient_term(vec3 ambient_intensity, vec3 ka)
{
    return ambient_intensity * ka;
}

float n_dot_l(vec3 normal, vec3 to_light)
{
    return dot(normal, to_light);
}

float reflection_cosine(vec3 normal, vec3 to_viewer, vec3 to_light, float cos_theta)
{
    vec3 reflected = 2.0 * cos_theta * normal - to_light;
    // Clipped to [0, 1]: rounding can push R.V a hair above 1, and x^1e7 would then overflow.
    return clamp(dot(reflected, to_viewer), 0.0, 1.0);
}

float half_vector_cosine(vec3 normal, vec3 to_viewer, vec3 to_light)
{
    vec3 half_vector = to_light + to_viewer;
    float len = length(half_vector);
    // L = -V exactly: H has no direction, N.H is taken as 0
    return clamp(len > 0.0 ? dot(normal, half_vector) / len : 0.0, 0.0, 1.0);
}

// ---- shading/illumination.py: the conventions of real pipelines ---------------------------
const float RECIPROCAL_PI = 0.3183098861837907;  // illumination.RECIPROCAL_PI (three.js's)

vec3 diffuse_reflectance(vec3 kd, bool over_pi)
{
    return over_pi ? kd * RECIPROCAL_PI : kd;
}

vec3 ambient_reflectance(vec3 ka, vec3 kd, bool from_kd)
{
    return from_kd ? diffuse_reflectance(kd, true) : ka;
}

float specular_normalization(float shininess)
{
    // three.js's G * D without the lobe: 0.25 * (1/pi) * (0.5 n + 1) = (n + 2) / (8 pi)
    return 0.25 * (RECIPROCAL_PI * (shininess * 0.5 + 1.0));
}

float view_half_cosine(vec3 to_viewer, vec3 to_light)
{
    vec3 half_vector = to_light + to_viewer;
    float len = length(half_vector);
    // L = -V exactly: H has no direction, v is taken as 0
    return clamp(len > 0.0 ? dot(to_viewer, half_vector) / len : 0.0, 0.0, 1.0);
}

vec3 fresnel_reflectance(vec3 ks, float cos_vh, int form)
{
    float s;
    if (form == 1) {
        float one_minus = 1.0 - cos_vh;
        s = (one_minus * one_minus) * (one_minus * one_minus) * one_minus;
    } else {
        s = exp2((-5.55473 * cos_vh - 6.98316) * cos_vh);  // three.js's F_Schlick
    }
    return ks * (1.0 - s) + s;  // F0 (1 - s) + F90 s with F90 = 1
}

float highlight_weight(float lobe, float shininess, float cos_theta, bool cosine, bool normalized)
{
    if (normalized) {
        lobe = lobe * specular_normalization(shininess);
    }
    if (cosine) {
        lobe = lobe * max(cos_theta, 0.0);
    }
    return lobe;
}

float inverse_power_factor(float distance, vec3 coefficients)
{
    vec3 c = coefficients;
    // d^k for the one non-zero term c_k, as products
    float power = c.z > 0.0 ? distance * distance : (c.y > 0.0 ? distance : 1.0);
    float ck = c.x + c.y + c.z;
    return 1.0 / (ck * max(power, 0.01));  // three.js's getDistanceAttenuation floor
}

float range_window(float distance, float light_range)
{
    if (!(light_range > 0.0)) {
        return 1.0;
    }
    float x = distance / light_range;
    float x2 = x * x;
    float w = clamp(1.0 - x2 * x2, 0.0, 1.0);
    return w * w;
}

float linear_range_factor(float distance, float light_range)
{
    if (!(light_range > 0.0)) {
        return 1.0;
    }
    return max(1.0 - distance / light_range, 0.0);  // Babylon.js's computeLighting attenuation
}

float bounded_exponent(float shininess, float floor_value, float cap)
{
    float n = max(shininess, floor_value);
    return cap > 0.0 ? min(n, cap) : n;
}

vec3 clamped_color(vec3 ambient, vec3 diffuse, vec3 specular, vec3 cue, int terms)
{
    // cue is 0 without a depth cue: adding it changes nothing (x + 0 = x), as numpy's cue = None
    if (terms == 0) {
        return clamp(ambient + diffuse + specular + cue, 0.0, 1.0);
    }
    vec3 primary = clamp(ambient + diffuse + cue, 0.0, 1.0);
    return primary + (terms == 1 ? clamp(specular, 0.0, 1.0) : specular);
}

float light_falloff(float distance, vec3 coefficients, float min_distance, bool inverse_power)
{
    return inverse_power ? inverse_power_factor(distance, coefficients)
                         : attenuation_factor(distance, coefficients, min_distance);
}

float smoothstep_curve(double edge0, double edge1, float x)
{
    // numpy's np.float32(edge0) and np.float32(edge1 - edge0): the span rounded once, from float64
    float t = clamp((x - float(edge0)) / float(edge1 - edge0), 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}

float smoothstep_depth_cue_factor(float distance, double near, double far)
{
    return 1.0 - smoothstep_curve(near, far, distance);
}

float view_depth(vec3 point, vec3 eye, vec3 forward)
{
    // float64 like numpy's, then rounded to float32
    dvec3 d = dvec3(point) - dvec3(eye);
    dvec3 f = dvec3(forward);
    return float(d.x * f.x + d.y * f.y + d.z * f.z);
}

void direct_terms(vec3 normal, vec3 to_viewer, vec3 to_light, vec3 incident, vec3 kd, vec3 ks,
                  float shininess, bool specular, bool blinn, out vec3 diffuse, out vec3 spec)
{
    float cos_theta = n_dot_l(normal, to_light);
    bool lit = cos_theta > 0.0;
    diffuse = incident * kd * max(cos_theta, 0.0);
    if (!specular) {
        spec = vec3(0.0);
        return;
    }
    float cosine = blinn ? half_vector_cosine(normal, to_viewer, to_light)
                         : reflection_cosine(normal, to_viewer, to_light, cos_theta);
    // numpy's 0**0 = 1 and 0**n = 0; GLSL leaves pow(0, y) undefined for y <= 0, so spell it out.
    float lobe = shininess == 0.0 ? 1.0 : (cosine > 0.0 ? pow(cosine, shininess) : 0.0);
    vec3 reflect_ks = ks;
    if (u_specular_cosine || u_specular_normalized || u_fresnel != 0) {  // (the gate is applied below)
        lobe = highlight_weight(lobe, shininess, cos_theta, u_specular_cosine, u_specular_normalized);
        if (u_fresnel != 0) {
            reflect_ks = fresnel_reflectance(ks, view_half_cosine(to_viewer, to_light), u_fresnel);
        }
    }
    spec = (lit || u_specular_ungated) ? incident * reflect_ks * lobe : vec3(0.0);
}

float depth_cue_factor(float distance, int mode, double near, double far, float density)
{
    float f;
    if (mode == 1) {
        f = (float(far) - distance) / float(far - near);  // numpy's span, rounded once from float64
    } else if (mode == 2) {
        f = exp(-density * distance);
    } else {
        float x = density * distance;
        f = exp(-(x * x));
    }
    return clamp(f, 0.0, 1.0);
}

void apply_depth_cue(inout vec3 ambient, inout vec3 diffuse, inout vec3 specular, float factor, vec3 color,
                     out vec3 cue)
{
    ambient *= factor;
    diffuse *= factor;
    specular *= factor;
    cue = (1.0 - factor) * color;
}

// ---- shading/lights.py ---------------------------------------------------------------------
vec3 unit_vector(vec3 v, out float d)
{
    d = length(v);
    if (!(d > 1e-18 && d < 1e18)) {
        // x*x under- or overflows float32 out there; numpy's _unit works in float64, so does this
        dvec3 w = dvec3(v);
        double dd = sqrt(w.x * w.x + w.y * w.y + w.z * w.z);
        d = float(dd);
        return dd > 0.0LF ? vec3(w / dd) : vec3(0.0);
    }
    // A light exactly at the point has no direction: L = 0 gives N.L = 0, no contribution.
    return d > 0.0 ? v / d : vec3(0.0);
}

void point_light_sample(PointLight light, vec3 point, float eye_distance, out vec3 to_light, out vec3 intensity)
{
    float dist;
    to_light = unit_vector(light.position.xyz - point, dist);
    float att_distance = light.attenuation.w != 0.0 ? eye_distance : dist;
    float att = light_falloff(att_distance, light.attenuation.xyz, u_min_distance, u_inverse_power);
    if (light.position.w > 0.0) {
        att = att * (u_linear_range ? linear_range_factor(dist, light.position.w)
                                    : range_window(dist, light.position.w));
    }
    intensity = att * light.intensity.rgb;
}

void directional_sample(DirectionalLight light, float eye_distance, out vec3 to_light, out vec3 intensity)
{
    to_light = light.to_light.xyz;
    // A light at infinity is attenuated only by the viewer distance (when asked for).
    float att = light.attenuation.w != 0.0 ? light_falloff(eye_distance, light.attenuation.xyz, u_min_distance,
                                                           u_inverse_power)
                                           : 1.0;
    intensity = light.attenuation.w != 0.0 ? att * light.intensity.rgb : light.intensity.rgb;
}

void area_light_sample(AreaLight light, uint k, vec3 point, uint id, float eye_distance, out vec3 to_light,
                       out vec3 intensity)
{
    vec2 st = u_fixed_area_samples ? vec2(lattice_2d(k, light.info.x))
                                   : stratified_2d(k, light.info.x, u_seed, light.info.y, id);
    vec3 sample_point = light.corner.xyz + st.x * light.edge1.xyz + st.y * light.edge2.xyz;
    float dist;
    to_light = unit_vector(sample_point - point, dist);
    // Lambertian emitter, one-sided: cos theta at the light, zero behind it.
    float cos_light = max(0.0, -dot(to_light, light.normal.xyz));
    float weight = light.normal.w * cos_light;  // (area / samples) * cos_light
    float att = light_falloff(light.attenuation.w != 0.0 ? eye_distance : dist, light.attenuation.xyz,
                              u_min_distance, u_inverse_power);
    intensity = (weight * att) * light.radiance.rgb;
}

// ---- shading/shade.py ----------------------------------------------------------------------
// Shader.depth_cue_weight: the cue's distance (eye distance or view depth) and curve.
float depth_cue_weight(vec3 position, float eye_distance)
{
    float d = u_depth_cue_view_depth ? view_depth(position, u_camera, u_forward) : eye_distance;
    if (u_depth_cue_smoothstep) {
        return smoothstep_depth_cue_factor(d, u_depth_cue_near, u_depth_cue_far);
    }
    return depth_cue_factor(d, u_depth_cue_mode, u_depth_cue_near, u_depth_cue_far, u_depth_cue_density);
}

// Ambient, diffuse, specular and depth cue at one point: N already faces the viewer, V is unit,
// id picks the area-light random streams (pixel index, vertex index or triangle index).
void shade(vec3 position, vec3 normal, vec3 to_viewer, Material m, uint id,
           out vec3 ambient, out vec3 diffuse, out vec3 specular, out vec3 cue)
{
    ambient = u_ambient_on ? ambient_term(u_ambient, ambient_reflectance(m.ka.rgb, m.kd.rgb, u_ambient_from_kd))
                           : vec3(0.0);
    vec3 kd = diffuse_reflectance(m.kd.rgb, u_diffuse_over_pi);
    diffuse = vec3(0.0);
    specular = vec3(0.0);
    cue = vec3(0.0);
    float eye_distance = viewer_distance(position, u_camera);
    bool blinn = m.shininess.y != 0.0;
    float shininess = bounded_exponent(m.shininess.x, u_exponent_floor, u_exponent_cap);
    vec3 to_light, incident, d, s;
    for (int i = 0; i < u_point_count; ++i) {
        point_light_sample(point_lights[i], position, eye_distance, to_light, incident);
        direct_terms(normal, to_viewer, to_light, incident, kd, m.ks.rgb, shininess, u_specular_on, blinn,
                     d, s);
        diffuse += d;
        specular += s;
    }
    for (int i = 0; i < u_directional_count; ++i) {
        directional_sample(directional_lights[i], eye_distance, to_light, incident);
        direct_terms(normal, to_viewer, to_light, incident, kd, m.ks.rgb, shininess, u_specular_on, blinn,
                     d, s);
        diffuse += d;
        specular += s;
    }
    for (int i = 0; i < u_area_count; ++i) {
        AreaLight light = area_lights[i];
        for (uint k = 0u; k < light.info.x; ++k) {
            area_light_sample(light, k, position, id, eye_distance, to_light, incident);
            direct_terms(normal, to_viewer, to_light, incident, kd, m.ks.rgb, shininess, u_specular_on,
                         blinn, d, s);
            diffuse += d;
            specular += s;
        }
    }
    if (u_depth_cue_mode != 0 && !defer_depth_cue) {
        float f = depth_cue_weight(position, eye_distance);
        apply_depth_cue(ambient, diffuse, specular, f, u_depth_cue_color, cue);
    }
}

// raster/software.py fragment_depth_cue: the cue at the pixel's point, on the interpolated un-cued
// layers and the interpolated (clamped) beauty.
void fragment_depth_cue(vec3 position, inout vec3 ambient, inout vec3 diffuse, inout vec3 specular,
                        inout vec3 beauty, out vec3 cue)
{
    float f = depth_cue_weight(position, viewer_distance(position, u_camera));
    apply_depth_cue(ambient, diffuse, specular, f, u_depth_cue_color, cue);
    beauty = beauty * f + cue;
}

// raster/software.py Frame.lobe_viewer: the V of the highlight under the [raster] viewer convention.
vec3 lobe_viewer(vec3 toward_eye)
{
    return u_infinite_viewer ? -u_forward : toward_eye;
}

// raster/software.py Frame.clamped: a vertex colour clamped to [0, 1] before interpolation.
vec3 vertex_beauty(vec3 ambient, vec3 diffuse, vec3 specular, vec3 cue)
{
    if (u_clamp_vertex && u_clamp_terms != 0) {  // the parts clamped apart (clamped_color)
        return clamped_color(ambient, diffuse, specular, cue, u_clamp_terms);
    }
    // The sum as before, in its own statement: Mesa may re-associate it with clamped_color's otherwise.
    vec3 beauty = ambient + diffuse + specular + cue;
    return u_clamp_vertex ? clamp(beauty, 0.0, 1.0) : beauty;
}

// Screen-space interpolation through GL's perspective-correct interpolators: a vertex sends its
// values times its camera depth z and z itself (interpolation_weight), and the fragment divides
// (screen_interpolated): sum(b z A) / sum(b z) = sum(a A) with a_k proportional to b_k z_k, the
// image-plane weights (raster/software.py screen_weights). Unlike "noperspective" varyings this
// stays exact for triangles the driver clips.
float interpolation_weight(vec4 clip)
{
    return u_screen_interpolation ? clip.w : 1.0;
}

vec3 screen_interpolated(vec3 weighted, float weight)
{
    return u_screen_interpolation ? weighted / weight : weighted;
}

// raytrace.renderer.surface_points' two-sided rule: +1 where the geometric normal faces the viewer;
// lit_sides = "front" (one-sided lighting, raster/software.py two_sided(both=False)): always +1.
float facing_sign(vec3 geometric, vec3 to_viewer)
{
    return (u_lit_front_only || dot(geometric, to_viewer) >= 0.0) ? 1.0 : -1.0;
}
