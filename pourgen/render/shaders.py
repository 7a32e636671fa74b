"""GLSL sources of the render passes (OpenGL 3.3 core).

Every mesh pass shares :data:`MESH_VS` with an ``invariant`` position, so a mesh covers
exactly the same pixels in the colour, label and depth passes: a visible-class pixel is
always inside that object's amodal mask. Matrices arrive column-major. The projection
flips y (and the front face is clockwise to match), so every target is stored top row
first, as images are, and reads back without a flip.
"""

MESH_VS = """
#version 330
invariant gl_Position;
uniform mat4 u_model;   // body -> world
uniform mat4 u_view;    // world -> camera
uniform mat4 u_proj;    // camera -> clip
in vec3 in_position;    // body frame, metres
in vec3 in_normal;
out vec3 v_body;
out vec3 v_world;
out vec3 v_view;
out vec3 v_normal_world;
out vec3 v_normal_view;
void main() {
    vec4 world = u_model * vec4(in_position, 1.0);
    vec4 view = u_view * world;
    gl_Position = u_proj * view;
    v_body = in_position;
    v_world = world.xyz;
    v_view = view.xyz;
    v_normal_world = mat3(u_model) * in_normal;
    v_normal_view = mat3(u_view) * v_normal_world;
}
"""

# Opaque surfaces, one program per kind (compile-time branches: llvmpipe would otherwise
# pay for every branch on every fragment): "container" (texture wrapped about the body z
# axis, lit from both sides), "table" (planar world-xy texture, lit, matt) and "backdrop"
# (the video frame, unlit, no depth). Writes the colour and camera-axis distance for the
# liquid pass, and the rgb, labels (visible class in A) and depth outputs, which the
# liquid pass then overwrites where the liquid is in front.
_OPAQUE_FS = """
#version 330
#define SURFACE_{kind}
const float TAU = 6.28318530718;
uniform sampler2D u_texture;
uniform vec2 u_tex_scale;
uniform vec2 u_tex_offset;
uniform float u_class;        // visible class written to the labels: 0 table, 1 pourer, 2 target
uniform vec3 u_eye_world;
uniform vec3 u_light_dir[2];  // world, towards the lights
uniform vec3 u_light_rgb[2];
uniform vec3 u_ambient_rgb;
uniform float u_shininess;
uniform float u_specular;
in vec3 v_body;
in vec3 v_world;
in vec3 v_view;
in vec3 v_normal_world;
layout(location = 0) out vec4 f_color;     // sampled by the liquid pass
layout(location = 1) out float f_distance;  // camera-axis distance (m), sampled by the liquid pass
layout(location = 2) out vec4 o_rgb;
layout(location = 3) out vec4 o_labels;
layout(location = 4) out uint o_depth_mm;
void main() {
#if defined(SURFACE_CONTAINER)
    vec3 albedo = textureLod(u_texture, vec2(atan(v_body.y, v_body.x) / TAU, v_body.z) * u_tex_scale, 0.0).rgb;
#elif defined(SURFACE_TABLE)
    vec3 albedo = texture(u_texture, v_world.xy * u_tex_scale).rgb;  // mip-mapped: the table recedes
#else
    vec3 albedo = textureLod(u_texture, v_body.xy * u_tex_scale + u_tex_offset, 0.0).rgb;
#endif
#if defined(SURFACE_BACKDROP)
    vec3 rgb = albedo;
    o_depth_mm = 0u;   // a picture, not a surface
#else
    vec3 n = normalize(v_normal_world);
    vec3 to_eye = normalize(u_eye_world - v_world);
    if (dot(n, to_eye) < 0.0) n = -n;   // open containers are seen from both sides
    vec3 rgb = albedo * u_ambient_rgb;
    for (int i = 0; i < 2; ++i) {
        float lambert = max(dot(n, u_light_dir[i]), 0.0);
        rgb += u_light_rgb[i] * albedo * lambert;
#if defined(SURFACE_CONTAINER)
        vec3 h = normalize(u_light_dir[i] + to_eye);
        rgb += u_light_rgb[i] * (lambert > 0.0 ? u_specular * pow(max(dot(n, h), 0.0), u_shininess) : 0.0);
#endif
    }
    o_depth_mm = uint(clamp(floor(-v_view.z * 1000.0 + 0.5), 0.0, 65535.0));
#endif
    f_color = vec4(clamp(rgb, 0.0, 1.0), 1.0);
    f_distance = -v_view.z;
    o_rgb = f_color;
    o_labels = vec4(0.0, 0.0, 0.0, u_class / 255.0);
}
"""
OPAQUE_KINDS = ("container", "table", "backdrop")


def opaque_fs(kind: str) -> str:
    """The opaque fragment shader for surfaces of ``kind`` (one of :data:`OPAQUE_KINDS`)."""
    if kind not in OPAQUE_KINDS:
        raise ValueError(f"unknown opaque surface kind {kind!r}")
    return _OPAQUE_FS.replace("{kind}", kind.upper())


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
# the front and back surfaces (screen-space, the back surface read at the same pixel),
# Schlick-Fresnel reflection of the equirectangular environment, Blinn-Phong highlights.
# The liquid has no colour or opacity of its own.
_LIQUID_FRONT_FS = """
#version 330
{defines}
const float PI = 3.14159265359;
uniform sampler2D u_opaque_color;
uniform sampler2D u_opaque_distance;
uniform sampler2D u_back;
uniform sampler2D u_env;
uniform mat4 u_proj;
uniform mat3 u_view_to_world;
uniform vec2 u_size;
uniform float u_ior;
uniform float u_reflectivity;  // Schlick F0 (REFLECTION is defined when it is > 0)
uniform vec3 u_light_dir_view[2];
uniform vec3 u_light_rgb[2];
uniform float u_liquid_shininess;
uniform float u_liquid_specular;
uniform float u_liquid_class;
in vec3 v_view;
in vec3 v_normal_view;
layout(location = 0) out vec4 o_rgb;
layout(location = 1) out vec4 o_labels;
layout(location = 2) out uint o_depth_mm;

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

    vec3 refracted;
#if !defined(REFRACTION)
    refracted = texelFetch(u_opaque_color, px, 0).rgb;   // IOR 1: no bending at matched index
#else
    {
        vec3 t1 = refract(V, N, 1.0 / u_ior);
        vec3 nb = has_back ? normalize(back.xyz) : -N;     // outward normal at the exit
        if (dot(nb, t1) > 0.0) nb = -nb;
        vec3 t2 = refract(t1, nb, u_ior);
        if (dot(t2, t2) == 0.0) t2 = reflect(t1, nb);       // total internal reflection
        vec3 p2 = v_view + t1 * ((z_back - z_front) / max(-t1.z, 0.05));
        float beyond = max(z_opaque - z_back, 0.0);
        vec3 p3 = p2 + t2 * (beyond / max(abs(t2.z), 0.05));
        vec2 offset = to_pixel(p3) - to_pixel(v_view);
        refracted = texture(u_opaque_color, (gl_FragCoord.xy + offset) / u_size).rgb;
    }
#endif
    vec3 rgb = refracted;
#if defined(REFLECTION)
    {
        float cos_i = clamp(-dot(V, N), 0.0, 1.0);
        float fresnel = u_reflectivity + (1.0 - u_reflectivity) * pow(1.0 - cos_i, 5.0);
        vec3 r = normalize(u_view_to_world * reflect(V, N));
        vec2 uv = vec2(atan(r.y, r.x) / (2.0 * PI) + 0.5, acos(clamp(r.z, -1.0, 1.0)) / PI);
        rgb = mix(rgb, textureLod(u_env, uv, 0.0).rgb, fresnel);
    }
#endif
#if defined(HIGHLIGHTS)
    {
        for (int i = 0; i < 2; ++i) {
            vec3 h = normalize(u_light_dir_view[i] - V);
            rgb += u_liquid_specular * u_light_rgb[i] * pow(max(dot(N, h), 0.0), u_liquid_shininess);
        }
    }
#endif
    o_rgb = vec4(clamp(rgb, 0.0, 1.0), 1.0);
    o_labels = vec4(0.0, 0.0, 0.0, u_liquid_class / 255.0);
    o_depth_mm = uint(clamp(floor(z_front * 1000.0 + 0.5), 0.0, 65535.0));
}
"""

def liquid_front_fs(refraction: bool, reflection: bool, highlights: bool) -> str:
    """The liquid shader with only the terms in use compiled in (llvmpipe would otherwise
    evaluate every branch): refraction (IOR != 1), reflection (reflectivity > 0), highlights."""
    flags = {"REFRACTION": refraction, "REFLECTION": reflection, "HIGHLIGHTS": highlights}
    return _LIQUID_FRONT_FS.replace("{defines}", "\n".join(f"#define {k}" for k, on in flags.items() if on))


# Amodal masks of the containers: depth test off, each drawn with a colour mask that
# passes only its own channel of the labels.
AMODAL_FS = """
#version 330
out vec4 f_mask;
void main() {
    f_mask = vec4(1.0);
}
"""
