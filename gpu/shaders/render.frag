#version 430
// Radiance towards the camera under a point light: L = f(beta; wi, wo) I cos(theta_i) / r^2,
// f the planner's one-lobe Lafortune model with beta from the atlas-space parameter map, cast
// shadows from the light's depth map.
in vec3 object_position;
in vec3 object_normal;
in vec2 uv;
layout(location = 0) out float radiance;
layout(location = 1) out uvec2 masks;  // object, shadow
// Where the pixel sees the surface and its shading normal (object frame), for truths that are
// evaluated per pixel off the GPU.
layout(location = 2) out vec4 surface_position;
layout(location = 3) out vec4 surface_normal;

uniform sampler2D parameters;  // atlas-sized, RGBA = rho_d, c_xy, c_z, N
uniform isampler2D texel_triangle;  // atlas-sized: the triangle each texel lies on, -1 for none
uniform sampler2D light_depth;  // linear depth from the light, framing the unit sphere
uniform vec3 camera_centre;
uniform vec3 light_position;
uniform float light_intensity;
uniform float bias_constant;
uniform float bias_slope;

vec3 any_perpendicular(vec3 n) {
  vec3 a = abs(n.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0);
  return normalize(cross(n, a));
}

// The parameters of this fragment's triangle nearest its atlas position. A fragment at its
// triangle's rim lands on an atlas pixel of a neighbouring triangle (maybe of another chart and
// material) or of none: never take another triangle's parameters while the triangle has its own.
// A triangle without a texel within reach (a sampled atlas) takes the filled map's.
vec4 parameters_here() {
  ivec2 size = textureSize(parameters, 0);
  vec2 p = uv * vec2(size);
  ivec2 c = clamp(ivec2(floor(p)), ivec2(0), size - 1);
  if (texelFetch(texel_triangle, c, 0).r == gl_PrimitiveID) return texelFetch(parameters, c, 0);
  float best = 1e30;
  ivec2 at = c;
  for (int dy = -2; dy <= 2; ++dy)
    for (int dx = -2; dx <= 2; ++dx) {
      ivec2 q = c + ivec2(dx, dy);
      if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, size))) continue;
      if (texelFetch(texel_triangle, q, 0).r != gl_PrimitiveID) continue;
      vec2 d = vec2(q) + 0.5 - p;
      if (dot(d, d) < best) {
        best = dot(d, d);
        at = q;
      }
    }
  return texelFetch(parameters, at, 0);
}

bool shadowed(vec3 p, float cos_i) {
  vec3 f = normalize(-light_position);
  vec3 hint = abs(f.z) < 0.99 ? vec3(0.0, 0.0, 1.0) : vec3(1.0, 0.0, 0.0);
  vec3 r = normalize(cross(f, hint));
  vec3 u = cross(r, f);
  float d = length(light_position);
  float tan_half = 1.0 / sqrt(d * d - 1.0);
  vec3 q = p - light_position;
  float z = dot(q, f);
  float W = float(textureSize(light_depth, 0).x);
  ivec2 px = ivec2(floor(0.5 * W * (1.0 + dot(q, r) / (z * tan_half))), floor(0.5 * W * (1.0 + dot(q, u) / (z * tan_half))));
  px = clamp(px, ivec2(0), ivec2(int(W) - 1));
  float tan_angle = sqrt(max(0.0, 1.0 - cos_i * cos_i)) / max(cos_i, 1e-3);
  float bias = z * (2.0 * tan_half / W) * (bias_constant + bias_slope * min(tan_angle, 10.0));
  return z > texelFetch(light_depth, px, 0).r + bias;
}

void main() {
  vec3 n = normalize(object_normal);
  vec3 to_light = light_position - object_position;
  float r2 = dot(to_light, to_light);
  vec3 wi = to_light / sqrt(r2);
  vec3 wo = normalize(camera_centre - object_position);
  if (dot(wo, n) < 0.0) n = -n;  // seen from behind (open or thin geometry)
  float cos_i = dot(wi, n);
  bool dark = cos_i <= 0.0 || shadowed(object_position, cos_i);
  radiance = 0.0;
  if (!dark) {
    vec4 beta = parameters_here();
    vec3 t = any_perpendicular(n), b = cross(n, t);
    vec3 li = vec3(dot(wi, t), dot(wi, b), cos_i), lo = vec3(dot(wo, t), dot(wo, b), dot(wo, n));
    float base = beta.y * (li.x * lo.x + li.y * lo.y) + beta.z * li.z * lo.z;
    float f = beta.x + (base > 0.0 ? pow(base, beta.w) : 0.0);
    radiance = f * light_intensity * cos_i / r2;
  }
  masks = uvec2(1u, dark ? 1u : 0u);
  surface_position = vec4(object_position, 1.0);
  surface_normal = vec4(n, 0.0);
}
