"""GLSL sources of the render passes (OpenGL 3.3 core).

Every mesh pass shares :data:`MESH_VS` with an ``invariant`` position, so a mesh covers
exactly the same pixels in the colour, label and depth passes: a visible-class pixel is
always inside that object's amodal mask. Matrices arrive column-major. The projection
flips y (and the front face is clockwise to match), so every target is stored top row
first, as images are, and reads back without a flip.
"""

from enum import Enum

_MESH_VS = """
#version 330
{defines}
invariant gl_Position;
uniform mat4 u_model;   // body -> world
uniform mat4 u_view;    // world -> camera
uniform mat4 u_proj;    // camera -> clip
uniform mat4 u_light_matrix;  // world -> (shadow-map uv, distance along the key light in metres)
uniform float u_shadow_offset_m;  // shadow lookups start this far out along the surface normal
in vec3 in_position;    // body frame, metres
in vec3 in_normal;
out vec3 v_body;
out vec3 v_world;
out vec3 v_view;
out vec3 v_normal_world;
out vec3 v_normal_view;
out vec3 v_light;       // where the surface lies in the shadow map (affine: interpolates exactly)
#if defined(SKY_ATTRIBUTE)
in vec4 in_sky;         // this vertex's environment irradiance (its own walls in the way), open share
in vec3 in_sky_wet;     // the same under a level liquid surface (occlusion.submerged_irradiance)
out vec4 v_sky;
out vec3 v_sky_wet;
#endif
void main() {
#if defined(SKY_ATTRIBUTE)
    v_sky = in_sky;
    v_sky_wet = in_sky_wet;
#endif
    vec4 world = u_model * vec4(in_position, 1.0);
    vec4 view = u_view * world;
    gl_Position = u_proj * view;
    v_body = in_position;
    v_world = world.xyz;
    v_view = view.xyz;
    v_normal_world = mat3(u_model) * in_normal;
    v_normal_view = mat3(u_view) * v_normal_world;
    // The outward normal of a solid points to the free side, where the light comes from.
    v_light = (u_light_matrix * vec4(world.xyz + u_shadow_offset_m * normalize(v_normal_world), 1.0)).xyz;
}
"""
MESH_VS = _MESH_VS.replace("{defines}", "")
# Containers: the same positions (so the same pixels), plus the per-vertex sky light
# baked with their own walls in the way (``pourgen.render.occlusion``).
CONTAINER_VS = _MESH_VS.replace("{defines}", "#define SKY_ATTRIBUTE")

# Light and colour shared by the opaque and liquid shaders. Radiance is linear. Diffuse
# light is the directional key light (the environment's main light, shadowed) plus the
# irradiance of the rest of the environment from 9 spherical harmonics; glossy coats
# reflect the mip-mapped environment map itself (the main light's highlight included).
# ``tone`` maps radiance times the exposure to display values: the ACES filmic fit
# (Narkowicz 2015) and a display gamma of 2 (a square root: llvmpipe's pow costs several
# times as much; ``pourgen.render.lighting.tone_map`` is the same in numpy). Albedo
# textures are sRGB, decoded to linear by the sampler.
LIGHTING_GLSL = """
const float PI = 3.14159265359;
uniform sampler2D u_env;       // equirectangular radiance, zenith row first, mip-mapped
uniform mat3 u_world_to_env;   // the environment's rotation about world z
uniform vec3 u_sh[9];          // irradiance harmonics of u_env less its key light (band factors folded in)
uniform float u_exposure;      // linear factor before the tone curve
uniform vec3 u_key_dir;        // world, towards the main light
uniform vec3 u_key_rgb;        // its irradiance on a surface facing it

vec2 env_uv(vec3 d_world) {
    vec3 d = u_world_to_env * d_world;
    return vec2(atan(d.y, d.x) / (2.0 * PI) + 0.5, acos(clamp(d.z, -1.0, 1.0)) / PI);
}
vec3 env_radiance(vec3 d_world, float lod) {
    return textureLod(u_env, env_uv(d_world), lod).rgb;
}
vec3 env_irradiance(vec3 n_world) {
    vec3 n = u_world_to_env * n_world;
    vec3 e = u_sh[0] * 0.282095 + u_sh[1] * (0.488603 * n.y) + u_sh[2] * (0.488603 * n.z)
           + u_sh[3] * (0.488603 * n.x) + u_sh[4] * (1.092548 * n.x * n.y) + u_sh[5] * (1.092548 * n.y * n.z)
           + u_sh[6] * (0.315392 * (3.0 * n.z * n.z - 1.0)) + u_sh[7] * (1.092548 * n.x * n.z)
           + u_sh[8] * (0.546274 * (n.x * n.x - n.y * n.y));
    return max(e, vec3(0.0));
}
vec3 radiance_of(vec3 display) {   // the inverse of tone(): the radiance a display value stands for
    vec3 y = min(display * display, vec3(0.995));
    vec3 a = 2.43 * y - 2.51;
    vec3 b = 0.59 * y - 0.03;
    return (-b - sqrt(b * b - 4.0 * a * (0.14 * y))) / (2.0 * a) / u_exposure;
}
vec3 tone(vec3 radiance) {
    vec3 x = radiance * u_exposure;
    vec3 y = clamp((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0);
    return sqrt(y);
}
"""

# Opaque surfaces, one program per kind (compile-time branches: llvmpipe would otherwise
# pay for every branch on every fragment): "container" (texture wrapped about the body z
# axis, glazed: diffuse plus an environment-reflecting coat), "table" (planar world-xy
# texture, mip-mapped, its own coat), "backdrop" (a video frame, unlit, no depth) and
# "backdrop_env" (the environment seen in the camera's direction, with moving objects from
# an RGBA overlay). Containers are lit by their per-vertex sky light (the environment
# with their own walls in the way, ``pourgen.render.occlusion``), the table by the
# environment's harmonics, darkened where a container stands on it; both by the key
# light, shadowed by the shadow map (containers and liquid, the liquid letting part of
# the light through).
# Writes the colour (alpha: 0 where the environment itself is seen, so refraction can
# look it up by direction) and camera-axis distance for the liquid pass, and the rgb,
# labels (visible class in A) and depth outputs, which the liquid pass then overwrites
# where the liquid is in front.
_OPAQUE_FS = """
#version 330
#define SURFACE_{kind}
{beneath}
const float TAU = 6.28318530718;
{lighting}
uniform sampler2D u_texture;
uniform sampler2D u_shadow;        // distance along the key light of the nearest container (r), liquid (g)
uniform float u_shadow_offset_m;
uniform vec2 u_shadow_texel;       // one shadow-map texel: in uv, in metres
uniform vec3 u_table_irradiance;   // the table faces up: its environment irradiance is one value
uniform float u_shadow_radius;     // PCF radius in texels (the key light's angular size)
uniform float u_liquid_transmittance;
uniform vec4 u_contact[2];         // per container: footprint centre xy, radius, darkening at its edge
uniform mat4 u_model;
uniform vec2 u_tex_scale;
uniform vec2 u_tex_offset;
uniform float u_class;             // visible class written to the labels: 0 table, 1 pourer, 2 target
uniform vec3 u_eye_world;
uniform float u_f0;                // Schlick F0 of the coat, 0: matt
uniform float u_roughness;         // of the coat: how the reflected environment is blurred
uniform float u_env_lod;           // mip level of u_env matching u_roughness
in vec3 v_body;
in vec3 v_world;
in vec3 v_view;
in vec3 v_normal_world;
in vec3 v_light;
#if defined(BENEATH)
uniform sampler2D u_liquid_back;   // the liquid's nearest back surface (w: camera-axis distance, 0: none)
uniform vec4 u_box;                // drawn only within these pixels (x0, y0, x1, y1): around the liquid
const float BENEATH_TOLERANCE_M = 0.01;  // the floor a pool's back surface lies on (or in) stays
// A surface this near behind the liquid's back surface is what the liquid lies on: under it
const float SUBMERGED_M = 0.005;
uniform float u_ior;               // the liquid's
uniform vec3 u_table_submerged;    // the share of its sky light the table keeps under the liquid
#endif
#if defined(SURFACE_CONTAINER)
in vec4 v_sky;
in vec3 v_sky_wet;
#endif
layout(location = 0) out vec4 f_color;     // sampled by the liquid pass
layout(location = 1) out float f_distance;  // camera-axis distance (m), sampled by the liquid pass
layout(location = 2) out vec4 o_rgb;
layout(location = 3) out vec4 o_labels;
layout(location = 4) out uint o_depth_mm;
layout(location = 5) out vec4 f_irradiance;  // the light arriving here (the liquid's shadow aside), 0: none

vec2 key_visibility() {
    // Four taps on a rotated grid: a penumbra of the light's size. Outside the map the
    // sampler clamps to its border, which is always empty: lit.
    float depth = v_light.z - u_shadow_offset_m;
    float r = u_shadow_radius * u_shadow_texel.x;
    vec2 s0 = textureLod(u_shadow, v_light.xy + vec2(0.35, 1.0) * r, 0.0).rg;
    vec2 s1 = textureLod(u_shadow, v_light.xy + vec2(-0.35, -1.0) * r, 0.0).rg;
    vec2 s2 = textureLod(u_shadow, v_light.xy + vec2(1.0, -0.35) * r, 0.0).rg;
    vec2 s3 = textureLod(u_shadow, v_light.xy + vec2(-1.0, 0.35) * r, 0.0).rg;
    vec4 container = step(vec4(depth), vec4(s0.r, s1.r, s2.r, s3.r));   // 1: no container in front
    vec4 liquid = mix(vec4(u_liquid_transmittance), vec4(1.0), step(vec4(depth), vec4(s0.g, s1.g, s2.g, s3.g)));
    return 0.25 * vec2(dot(container, liquid), dot(container, vec4(1.0)));   // with the liquid's shadow, without
}

float contact_occlusion(vec3 p) {
    float ao = 1.0;
    for (int i = 0; i < 2; ++i) {
        vec4 c = u_contact[i];   // w: how dark right at the footprint (0: lifted off the table)
        float near = 1.0 - smoothstep(-0.2 * c.z, 0.5 * c.z, length(p.xy - c.xy) - c.z);
        ao *= 1.0 - c.w * near;
    }
    return ao;
}

#if defined(BENEATH)
// The key light's irradiance under a level liquid surface on a surface of normal n, per
// unit of what it gives a surface facing it in air: the Fresnel transmission of its
// direction (Schlick's), the beam narrowed as it bends towards the vertical, the cosine
// to the bent direction (occlusion.submerged_weights does the same for the sky).
float submerged_key(vec3 n) {
    float c = u_key_dir.z;
    if (c <= 0.0) return 0.0;
    float f0 = (u_ior - 1.0) * (u_ior - 1.0) / ((u_ior + 1.0) * (u_ior + 1.0));
    float m = 1.0 - c;
    float transmitted = 1.0 - (f0 + (1.0 - f0) * (m * m) * (m * m) * m);
    vec2 side = u_key_dir.xy / u_ior;
    vec3 bent = vec3(side, sqrt(max(1.0 - dot(side, side), 0.0)));
    return transmitted * c / max(bent.z, 1e-6) * max(dot(n, bent), 0.0);
}
#endif

void main() {
    bool submerged = false;
#if defined(BENEATH)
    // The surfaces under the liquid: whatever lies nearer than the liquid's back surface
    // here (the near rim of the bowl a pool lies in) is peeled away.
    if (any(lessThan(gl_FragCoord.xy, u_box.xy)) || any(greaterThanEqual(gl_FragCoord.xy, u_box.zw))) discard;
    float liquid_back = texelFetch(u_liquid_back, ivec2(gl_FragCoord.xy), 0).w;
    if (liquid_back > 0.0 && -v_view.z < liquid_back - BENEATH_TOLERANCE_M) discard;
    // What the liquid lies on (a pool's floor and walls) is lit through its surface; what
    // stands behind it across air (the table behind a stream) as in the opaque pass.
    submerged = liquid_back > 0.0 && -v_view.z < liquid_back + SUBMERGED_M;
#endif
#if defined(SURFACE_CONTAINER)
    vec3 albedo = textureLod(u_texture, vec2(atan(v_body.y, v_body.x) / TAU, v_body.z) * u_tex_scale, 0.0).rgb;
#elif defined(SURFACE_TABLE)
    vec3 albedo = texture(u_texture, v_world.xy * u_tex_scale).rgb;  // mip-mapped: the table recedes
#elif defined(SURFACE_BACKDROP)
    vec3 albedo = textureLod(u_texture, v_body.xy * u_tex_scale + u_tex_offset, 0.0).rgb;
#else
    vec4 overlay = textureLod(u_texture, v_body.xy * u_tex_scale + u_tex_offset, 0.0);
#endif
    float alpha = 1.0;
    vec4 irradiance = vec4(0.0);
#if defined(SURFACE_BACKDROP)
    vec3 rgb = albedo;
    o_depth_mm = 0u;   // a picture, not a surface
#elif defined(SURFACE_BACKDROP_ENV)
    vec3 dir = normalize(v_world - u_eye_world);
    vec3 radiance = env_radiance(dir, 0.0);
    if (overlay.a > 0.0) {   // an object passing: its albedo (sRGB-decoded) lit by the environment
        vec3 lit_object = overlay.rgb / PI * (env_irradiance(-dir) + u_key_rgb * max(dot(-dir, u_key_dir), 0.0));
        radiance = mix(radiance, lit_object, overlay.a);
    }
    vec3 rgb = tone(radiance);
    alpha = overlay.a;
    o_depth_mm = 0u;   // the environment is far away, not a surface
#else
    vec3 n = normalize(v_normal_world);
    vec3 to_eye = normalize(u_eye_world - v_world);
    float ambient = 1.0;
    vec3 seen_wall = vec3(0.0);
#if !defined(SURFACE_CONTAINER)
    ambient = contact_occlusion(v_world);
#endif
    if (dot(n, to_eye) < 0.0) n = -n;   // open containers are seen from both sides
    vec3 base = albedo;   // sRGB textures: decoded to linear when sampled
    float cos_key = max(dot(n, u_key_dir), 0.0);
    vec2 visible = cos_key > 0.0 ? key_visibility() : vec2(0.0);
    float key = cos_key * visible.x;
#if defined(SURFACE_TABLE)
    vec3 sky = u_table_irradiance * ambient;
#else
    // Containers: baked per vertex: only the sky the container's own walls leave open (deep in a cup
    // or bowl, the part of it seen over the rim), plus its one bounce off those walls.
    vec3 sky = v_sky.rgb;
    ambient = v_sky.a;
    seen_wall = (1.0 - v_sky.a) * base * sky / PI;   // what the coat reflects where a wall is in the way
#endif
    float key_share = key;
#if defined(BENEATH)
    if (submerged) {
#if defined(SURFACE_TABLE)
        sky *= u_table_submerged;
#else
        sky = v_sky_wet;   // its walls lit by sky and key light included
        seen_wall = vec3(0.0);
#endif
        // the key light refracted at the surface (its shadow map traced straight)
        key_share = submerged_key(n) * (cos_key > 0.0 ? visible.x : key_visibility().x);
    }
#endif
    vec3 radiance = base / PI * (sky + u_key_rgb * key_share);
    irradiance = vec4(sky + u_key_rgb * (cos_key * visible.y), 1.0);
    // a glaze under water reflects next to nothing (glass to water, not glass to air)
    if (u_f0 > 0.0 && !submerged) {
        float cos_v = max(dot(n, to_eye), 0.0);
        float m = 1.0 - cos_v;
        float f = u_f0 + (max(1.0 - u_roughness, u_f0) - u_f0) * (m * m) * (m * m) * m;
        // The reflected environment (the key light's highlight in it), or the inner wall.
        vec3 coat = env_radiance(reflect(-to_eye, n), u_env_lod) * ambient + seen_wall;
        radiance = mix(radiance, coat, f);
    }
    vec3 rgb = tone(radiance);
    o_depth_mm = uint(clamp(floor(-v_view.z * 1000.0 + 0.5), 0.0, 65535.0));
#endif
    f_color = vec4(rgb, alpha);
    f_distance = -v_view.z;
    f_irradiance = irradiance;
    o_rgb = vec4(rgb, 1.0);
    o_labels = vec4(0.0, 0.0, 0.0, u_class / 255.0);
}
"""


class Surface(Enum):
    """The kinds of opaque surface, one program each (``SURFACE_<NAME>`` in :data:`_OPAQUE_FS`)."""

    CONTAINER = "container"
    TABLE = "table"
    BACKDROP = "backdrop"          # a video frame, unlit
    BACKDROP_ENV = "backdrop_env"  # the environment, with moving objects over it


def opaque_fs(surface: Surface, beneath: bool = False) -> str:
    """The opaque fragment shader for surfaces of kind ``surface``; with ``beneath``, for
    the surfaces under the liquid (what lies nearer than the liquid's back surface is
    discarded), which the liquid's refraction reads."""
    if not isinstance(surface, Surface):
        raise TypeError(f"not an opaque surface kind: {surface!r}")
    return (_OPAQUE_FS.replace("{kind}", surface.name).replace("{lighting}", LIGHTING_GLSL)
            .replace("{beneath}", "#define BENEATH" if beneath else ""))


def opaque_vs(surface: Surface) -> str:
    """The vertex shader of ``surface``: containers take their baked sky light per vertex."""
    return CONTAINER_VS if surface is Surface.CONTAINER else MESH_VS


# The shadow map of the key light: containers and liquid seen from the light
# (orthographic), the distance along the light of the nearest of each kept by MIN
# blending in a two-channel float target (no depth buffer): r containers, g liquid.
SHADOW_FS = """
#version 330
uniform vec2 u_caster;   // (1, 0): a container, (0, 1): the liquid
in vec3 v_view;
out vec2 f_distance;
void main() {
    // A selection, not a blend: 1e6 + (d - 1e6) would round d to 1/16 m in float32.
    f_distance = mix(vec2(1.0e6), vec2(-v_view.z), greaterThan(u_caster, vec2(0.5)));
}
"""


# The liquid with its own depth buffer: the nearest back face (the exit surface of a
# refracted ray: view normal, camera-axis distance) wins. For an open mesh all faces are
# drawn and front faces only mark coverage (w = -1) behind any back face; a closed mesh
# is drawn with front faces culled (its back faces cover its silhouette) by
# LIQUID_BACK_CLOSED_FS, which keeps early depth testing. The second output sets the
# liquid's amodal mask (the attachment's colour mask passes only B).
LIQUID_BACK_CLOSED_FS = """
#version 330
in vec3 v_view;
in vec3 v_normal_view;
layout(location = 0) out vec4 f_back;
layout(location = 1) out vec4 o_amodal;
void main() {
    o_amodal = vec4(1.0);
    f_back = vec4(normalize(v_normal_view), -v_view.z);
}
"""

LIQUID_BACK_FS = """
#version 330
const float BEHIND_EVERYTHING = 0.99999;
in vec3 v_view;
in vec3 v_normal_view;
layout(location = 0) out vec4 f_back;
layout(location = 1) out vec4 o_amodal;
void main() {
    o_amodal = vec4(1.0);
    if (gl_FrontFacing) {
        f_back = vec4(0.0, 0.0, 0.0, -1.0);
        gl_FragDepth = BEHIND_EVERYTHING;
    } else {
        f_back = vec4(normalize(v_normal_view), -v_view.z);
        gl_FragDepth = gl_FragCoord.z;
    }
}
"""

# Liquid front faces, depth-tested against the opaque depth buffer: refraction through
# the front and back surfaces (screen-space, the back surface read at the same pixel;
# where the refracted ray leaves the screen or meets the environment itself, the
# environment is looked up in the ray's direction), Schlick-Fresnel reflection of the
# environment, a highlight of the key light. With MEDIUM, the liquid absorbs and scatters
# along the refracted ray's path through it (front to back surface, or to the container
# behind): Beer-Lambert transmission and a diffuse term, the liquid's diffuse reflectance
# under the environment's irradiance (``pourgen.render.medium``, which is the same in numpy).
_LIQUID_FRONT_FS = """
#version 330
{defines}
{lighting}
uniform sampler2D u_opaque_color;
uniform sampler2D u_opaque_distance;
uniform sampler2D u_opaque_irradiance;  // the light on the opaque surface (a = 1 where there is one)
uniform sampler2D u_back;
uniform sampler2D u_beneath_color;     // the opaque pass's colour and distance with what lies nearer than
uniform sampler2D u_beneath_distance;  // the liquid's back surface peeled away: what refraction sees,
uniform vec4 u_beneath_box;            // drawn within these pixels (x0, y0, x1, y1; the opaque pass outside)
uniform mat4 u_proj;
uniform mat3 u_view_to_world;
uniform vec2 u_size;
uniform float u_ior;
uniform float u_reflectivity;  // Schlick F0 (REFLECTION is defined when it is > 0)
uniform float u_reflection_step_m;  // the reflected ray's steps against the opaque distances
uniform vec3 u_table_centre;   // view space: the table top's centre, its normal (up), its x and y axes
uniform vec3 u_table_up;
uniform vec3 u_table_x;
uniform vec3 u_table_y;
uniform float u_table_half_size_m;
uniform vec3 u_table_radiance; // the table's mean radiance, lit (lighting.table_radiance)
const int REFLECTION_STEPS = 16;
// each of the reflected ray's steps this much longer than the one before (the first 1.7 mm
// at 0.015 m of u_reflection_step_m: a wall just beside the surface is met, not jumped)
const float REFLECTION_GROWTH = 1.25;
const int REFLECTION_HALVINGS = 4;  // of the step in which the reflected ray went behind a surface
const int HIDDEN_STEPS = 4;
// the refracted ray's steps towards the floor a pool lies on, then halvings of the last
const int REFRACTION_STEPS = 8;
const int REFRACTION_HALVINGS = 4;
// deeper than a floor slopes within a few pixels, shallower than a rim stands over it
const float HIDDEN_TOLERANCE_M = 0.02;
// the back surface this near the opaque one behind it: the liquid lies in that container
const float CONTAINED_M = 0.005;
// distances this far apart within one texel's neighbours: an edge between two surfaces
const float EDGE_M = 0.01;
uniform vec3 u_key_dir_view;
uniform vec3 u_key_highlight;  // display colour of the key light's mirror image
uniform float u_liquid_shininess;
uniform float u_liquid_specular;
uniform float u_liquid_class;
uniform vec3 u_extinction;     // sigma_a + sigma_s', 1/m per channel
uniform vec3 u_diffuse_albedo; // the liquid's diffuse reflectance R_d (medium.diffuse_reflectance)
in vec3 v_view;
in vec3 v_normal_view;
layout(location = 0) out vec4 o_rgb;
layout(location = 1) out vec4 o_labels;
layout(location = 2) out uint o_depth_mm;

bool in_beneath(vec2 px) {
    return all(greaterThanEqual(px, u_beneath_box.xy)) && all(lessThan(px, u_beneath_box.zw));
}

// What refraction sees at uv (texel t): the surfaces under the liquid where they were drawn.
float under_distance(vec2 uv) {
    return in_beneath(uv * u_size) ? texture(u_beneath_distance, uv).r : texture(u_opaque_distance, uv).r;
}

float under_distance_texel(ivec2 t) {
    return in_beneath(vec2(t) + 0.5) ? texelFetch(u_beneath_distance, t, 0).r : texelFetch(u_opaque_distance, t, 0).r;
}

vec4 under_color(vec2 uv) {
    return in_beneath(uv * u_size) ? texture(u_beneath_color, uv) : texture(u_opaque_color, uv);
}

vec4 under_color_texel(ivec2 t) {
    return in_beneath(vec2(t) + 0.5) ? texelFetch(u_beneath_color, t, 0) : texelFetch(u_opaque_color, t, 0);
}

vec2 to_pixel(vec3 p) {
    vec4 c = u_proj * vec4(p, 1.0);
    return (c.xy / c.w * 0.5 + 0.5) * u_size;
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    float z_opaque = texelFetch(u_opaque_distance, px, 0).r;
    float z_front = -v_view.z;
    vec3 V = normalize(v_view);
    vec3 N = normalize(v_normal_view);
    if (dot(N, V) > 0.0) N = -N;
    vec4 back = texelFetch(u_back, px, 0);
    bool has_back = back.w > z_front;
    float z_back = has_back ? min(back.w, z_opaque) : z_front;

    // Light adds up as radiance: what is seen through the liquid (display values of the
    // opaque pass turned back into radiance) and what it reflects, tone-mapped once.
    vec3 refracted;
    float path_m;   // the (refracted) ray's length inside the liquid
#if !defined(REFRACTION)
    refracted = radiance_of(texelFetch(u_opaque_color, px, 0).rgb);   // IOR 1: no bending at matched index
    path_m = (z_back - z_front) / max(-V.z, 0.05);
#else
    {
        vec3 t1 = refract(V, N, 1.0 / u_ior);
        vec3 nb = has_back ? normalize(back.xyz) : -N;     // outward normal at the exit
        if (dot(nb, t1) > 0.0) nb = -nb;
        vec3 t2 = refract(t1, nb, u_ior);
        if (dot(t2, t2) == 0.0) t2 = reflect(t1, nb);       // total internal reflection
        path_m = (z_back - z_front) / max(-t1.z, 0.05);
        vec3 p2 = v_view + t1 * path_m;
        float beyond = max(z_opaque - z_back, 0.0);
        vec3 p3 = p2 + t2 * (beyond / max(abs(t2.z), 0.05));
        bool contained = has_back && z_opaque - z_back < CONTAINED_M;
        if (contained) {
            // The liquid lies on what is behind it (a pool on a bowl's floor): the ray bent
            // at the surface meets that floor, marched against the distances of the
            // surfaces under the liquid up to twice the estimate above, refined by halving.
            // From a low camera a ray bent steeply down meets a shallow pool's floor far
            // nearer than the view ray does, behind the container's near rim.
            float lo = 0.0;
            float hi = -1.0;
            for (int i = 1; i <= REFRACTION_STEPS; ++i) {
                float t = 2.0 * path_m * float(i) / float(REFRACTION_STEPS);
                vec3 p = v_view + t1 * t;
                vec2 at = (gl_FragCoord.xy + to_pixel(p) - to_pixel(v_view)) / u_size;
                if (-p.z >= under_distance(at)) {
                    hi = t;
                    break;
                }
                lo = t;
            }
            if (hi > 0.0) {
                for (int i = 0; i < REFRACTION_HALVINGS; ++i) {
                    float t = 0.5 * (lo + hi);
                    vec3 p = v_view + t1 * t;
                    vec2 at = (gl_FragCoord.xy + to_pixel(p) - to_pixel(v_view)) / u_size;
                    if (-p.z >= under_distance(at)) hi = t; else lo = t;
                }
                path_m = hi;
                p3 = v_view + t1 * hi;
            }
        }
        vec2 uv = (gl_FragCoord.xy + to_pixel(p3) - to_pixel(v_view)) / u_size;
        // Where something nearer hides the point the ray reaches on screen (the near rim
        // of a bowl over the floor under a shallow pool), step back towards the pixel
        // straight behind until what is seen lies as deep as the ray there.
        vec2 uv_behind = gl_FragCoord.xy / u_size;
        float z3 = -p3.z;
        // What the ray meets lies beyond the surface where it entered the liquid: a surface
        // nearer than that (the rim over a pool deep in a bowl, however close behind it
        // the floor the ray reaches) is never what it sees.
        for (int i = 1; i <= HIDDEN_STEPS; ++i) {
            if (under_distance(uv) > max(z3 - HIDDEN_TOLERANCE_M, z_front)) break;
            float s = float(i) / float(HIDDEN_STEPS);
            uv = mix(uv, uv_behind, 1.0 / float(HIDDEN_STEPS + 1 - i));
            z3 = mix(-p3.z, z_opaque, s);
        }
        // Bilinear within one surface; across an edge (the rim's bright line over the floor
        // behind it) the colour of the texel whose distance was tested, not a blend.
        ivec2 t00 = ivec2(clamp(floor(uv * u_size - 0.5), vec2(0.0), u_size - 2.0));
        vec4 d4 = vec4(under_distance_texel(t00),
                       under_distance_texel(t00 + ivec2(1, 0)),
                       under_distance_texel(t00 + ivec2(0, 1)),
                       under_distance_texel(t00 + ivec2(1, 1)));
        bool one_surface = max(max(d4.x, d4.y), max(d4.z, d4.w)) - min(min(d4.x, d4.y), min(d4.z, d4.w))
                           < EDGE_M;
        vec4 seen = one_surface ? under_color(uv)
                                : under_color_texel(ivec2(clamp(uv * u_size, vec2(0.0), u_size - 1.0)));
        bool on_screen = all(greaterThanEqual(uv, vec2(0.0))) && all(lessThanEqual(uv, vec2(1.0)));
        float surface = on_screen ? seen.a : 0.0;   // 0: the environment itself
        refracted = radiance_of(seen.rgb);
        // A surface the liquid lies on shines inside it: radiance over n^2 is what a ray
        // keeps across a surface, so seen from the air it is 1 / n^2 as bright as its
        // light gives it in the liquid (lit through the surface in the beneath pass).
        if (contained) refracted /= u_ior * u_ior;
        if (surface < 1.0) refracted = mix(env_radiance(u_view_to_world * t2, 0.0), refracted, surface);
    }
#endif
#if defined(MEDIUM)
    {
        vec3 transmitted = exp(-u_extinction * path_m);
        vec3 n_world = u_view_to_world * N;
        vec3 irradiance = env_irradiance(n_world) + u_key_rgb * max(dot(n_world, u_key_dir), 0.0);
        // Liquid lying in a container (its back against the wall or floor behind) is lit
        // as that wall is, the container's own walls in the way of sky and key light, and
        // never more than the open sky would light it.
        vec4 beneath = texelFetch(u_opaque_irradiance, px, 0);
        if (beneath.a > 0.5 && z_opaque - z_back < CONTAINED_M) irradiance = min(irradiance, beneath.rgb);
        refracted = transmitted * refracted + (1.0 - transmitted) * u_diffuse_albedo * irradiance / PI;
    }
#endif
#if defined(REFLECTION)
    float cos_i = clamp(-dot(V, N), 0.0, 1.0);
    float fresnel = u_reflectivity + (1.0 - u_reflectivity) * pow(1.0 - cos_i, 5.0);
    vec3 r = reflect(V, N);
    vec3 reflected = env_radiance(u_view_to_world * r, 0.0);
    // A reflected ray heading down meets the table (the environment's ground is beyond
    // it): where the table is seen on screen at that point, what is seen there (its
    // texture, its shadows); elsewhere on the table, the table's mean light.
    float height = dot(u_table_up, v_view - u_table_centre);
    float towards = -dot(u_table_up, r);
    if (towards > 0.0 && height > 0.0) {
        vec3 p = v_view + r * (height / towards);
        vec3 on_table = p - u_table_centre;
        if (max(abs(dot(on_table, u_table_x)), abs(dot(on_table, u_table_y))) < u_table_half_size_m) {
            reflected = u_table_radiance;
            vec2 uv = to_pixel(p) / u_size;
            if (p.z < -0.01 && all(greaterThanEqual(uv, vec2(0.0))) && all(lessThanEqual(uv, vec2(1.0)))
                    && abs(texture(u_opaque_distance, uv).r + p.z) < HIDDEN_TOLERANCE_M)
                reflected = radiance_of(texture(u_opaque_color, uv).rgb);
        }
    }
    // What the reflected ray meets first on screen (the far wall of the container the
    // liquid lies in, say): marched against the opaque distances in steps that grow from
    // a few millimetres (the wall beside the surface) to REFLECTION_STEPS times
    // u_reflection_step_m in all; met where the ray lies behind what is seen by less than
    // twice its last step.
    float step_m = u_reflection_step_m * float(REFLECTION_STEPS) * (REFLECTION_GROWTH - 1.0)
                   / (pow(REFLECTION_GROWTH, float(REFLECTION_STEPS)) - 1.0);
    float t = 0.0;
    for (int i = 1; i <= REFLECTION_STEPS; ++i) {
        t += step_m;
        vec3 p = v_view + r * t;
        if (p.z > -0.01) break;   // towards or behind the camera
        vec2 uv = to_pixel(p) / u_size;
        if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0)))) break;
        float z_seen = texture(u_opaque_distance, uv).r;
        bool met = -p.z > z_seen && -p.z < z_seen + 2.0 * step_m;
        if (met) {
            // where between this step and the last it went behind: halved a few times
            float lo = t - step_m;
            float hi = t;
            for (int k = 0; k < REFLECTION_HALVINGS; ++k) {
                float mid = 0.5 * (lo + hi);
                vec3 q = v_view + r * mid;
                vec2 at = to_pixel(q) / u_size;
                if (-q.z > texture(u_opaque_distance, at).r) { hi = mid; uv = at; } else lo = mid;
            }
            vec4 hit = texture(u_opaque_color, uv);
            if (hit.a > 0.5) reflected = radiance_of(hit.rgb);
            break;
        }
        step_m *= REFLECTION_GROWTH;
    }
    refracted = mix(refracted, reflected, fresnel);
#endif
#if defined(REFRACTION) || defined(REFLECTION) || defined(MEDIUM)
    vec3 rgb = tone(refracted);
#else
    vec3 rgb = texelFetch(u_opaque_color, px, 0).rgb;   // nothing bends or reflects: the pixel as it was
#endif
#if defined(HIGHLIGHTS)
    {
        vec3 h = normalize(u_key_dir_view - V);
        rgb += u_liquid_specular * u_key_highlight * pow(max(dot(N, h), 0.0), u_liquid_shininess);
    }
#endif
    o_rgb = vec4(clamp(rgb, 0.0, 1.0), 1.0);
    o_labels = vec4(0.0, 0.0, 0.0, u_liquid_class / 255.0);
    o_depth_mm = uint(clamp(floor(z_front * 1000.0 + 0.5), 0.0, 65535.0));
}
"""


def liquid_front_fs(refraction: bool, reflection: bool, highlights: bool, medium: bool = False) -> str:
    """The liquid shader with only the terms in use compiled in (llvmpipe would otherwise
    evaluate every branch): refraction (IOR != 1), reflection (reflectivity > 0),
    highlights, medium (the liquid absorbs or scatters)."""
    flags = {"REFRACTION": refraction, "REFLECTION": reflection, "HIGHLIGHTS": highlights, "MEDIUM": medium}
    defines = "\n".join(f"#define {k}" for k, on in flags.items() if on)
    return _LIQUID_FRONT_FS.replace("{defines}", defines).replace("{lighting}", LIGHTING_GLSL)


# Amodal masks of the containers: depth test off, each drawn with a colour mask that
# passes only its own channel of the labels.
AMODAL_FS = """
#version 330
out vec4 f_mask;
void main() {
    f_mask = vec4(1.0);
}
"""
