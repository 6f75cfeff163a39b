#version 430
// The objective of a batch of candidate views: invocation x of row y walks the texels of reach
// word x that view y's camera sees and light lights (the CPU evaluator's loop); workgroup
// (x, y) sums its 32 words (1024 texels) into partials[y * groups + x]; reduce.comp adds those
// up. The per-texel numerics are those of planner::UncertaintyField::gain, in double precision.
layout(local_size_x = 32) in;

struct Texel { dvec4 position; dvec4 normal; dvec4 tangent; dvec4 bitangent; };
struct View { dvec4 camera; dvec4 light; ivec4 slots; };  // slots: camera's, light's
layout(std430, binding = 0) readonly buffer Texels { Texel texels[]; };
layout(std430, binding = 1) readonly buffer Betas { dvec4 betas[]; };
layout(std430, binding = 2) readonly buffer States { double states[]; };
layout(std430, binding = 3) readonly buffer Views { View views[]; };
layout(std430, binding = 4) writeonly buffer Partials { double partials[]; };
layout(std430, binding = 5) readonly buffer Reach { uint reach[]; };

uniform int texel_count;
uniform int words;
uniform int groups;
uniform int stride;
uniform double cos_max;
uniform double cut;
uniform int norm_two;
uniform double level[5];
uniform double scale[5];

shared double sums[32];

const double LN2 = 0.69314718055994530942lf;

// log and exp in double precision (GLSL has them for float only), to ~1 ulp.
double dlog(double x) {
  int e;
  double m = frexp(x, e);
  if (m < 0.70710678118654752440lf) {
    m *= 2.0lf;
    e -= 1;
  }
  // log m = 2 atanh(s) = 2 s (1 + s^2/3 + s^4/5 + ...), |s| <= 0.1716.
  double s = (m - 1.0lf) / (m + 1.0lf), t = s * s;
  double p = 1.0lf / 23.0lf;
  p = p * t + 1.0lf / 21.0lf;
  p = p * t + 1.0lf / 19.0lf;
  p = p * t + 1.0lf / 17.0lf;
  p = p * t + 1.0lf / 15.0lf;
  p = p * t + 1.0lf / 13.0lf;
  p = p * t + 1.0lf / 11.0lf;
  p = p * t + 1.0lf / 9.0lf;
  p = p * t + 1.0lf / 7.0lf;
  p = p * t + 1.0lf / 5.0lf;
  p = p * t + 1.0lf / 3.0lf;
  p = p * t + 1.0lf;
  return 2.0lf * s * p + double(e) * LN2;
}

double dexp(double x) {
  if (x < -700.0lf) return 0.0lf;
  double n = floor(x / LN2 + 0.5lf);
  double r = x - n * LN2;  // |r| <= 0.347: Taylor to r^13
  double p = 1.0lf / 6227020800.0lf;
  p = p * r + 1.0lf / 479001600.0lf;
  p = p * r + 1.0lf / 39916800.0lf;
  p = p * r + 1.0lf / 3628800.0lf;
  p = p * r + 1.0lf / 362880.0lf;
  p = p * r + 1.0lf / 40320.0lf;
  p = p * r + 1.0lf / 5040.0lf;
  p = p * r + 1.0lf / 720.0lf;
  p = p * r + 1.0lf / 120.0lf;
  p = p * r + 1.0lf / 24.0lf;
  p = p * r + 1.0lf / 6.0lf;
  p = p * r + 0.5lf;
  p = p * r + 1.0lf;
  p = p * r + 1.0lf;
  return ldexp(p, int(n));
}

// Lane masks over the 4 parameters (vector selects: llvmpipe slows down badly on dynamically
// indexed local arrays).
const ivec4 kLanes = ivec4(0, 1, 2, 3);
dvec4 lane(dvec4 v, int i) { return mix(dvec4(0.0lf), v, equal(kLanes, ivec4(i))); }
double pick(dvec4 v, int i) {
  dvec4 l = lane(v, i);
  return l.x + l.y + l.z + l.w;
}
double sum4(dvec4 v) { return (v.x + v.y) + (v.z + v.w); }

// Offset above a[start] of the smallest eigenvalue of diag(a) + rho y y^T restricted to
// entries start..3 (see smallest_root_offset in planner/planner/src/uncertainty.cpp).
double root_offset(dvec4 a, dvec4 y2, int start, double rho) {
  double w = rho * pick(y2, start);
  if (!(w > 0.0lf)) return 0.0lf;
  if (start == 3) return w;
  double a0 = pick(a, start);
  double d1 = pick(a, start + 1) - a0;
  if (!(d1 > 0.0lf)) return 0.0lf;
  bvec4 above = greaterThan(kLanes, ivec4(start));
  dvec4 d = a - a0;
  dvec4 c0 = mix(dvec4(0.0lf), rho * y2, above);
  // A fixed count, as llvmpipe pays heavily for loops whose lanes exit apart: on the CPU the
  // same iteration reaches 1e-13 within 3 steps for 99.99 % of points (duck, 30 views); the
  // 4th step leaves the rest within ~1e-10.
  double x = 0.0lf;
  for (int it = 0; it < 4; ++it) {
    dvec4 r = 1.0lf / mix(dvec4(1.0lf), d - x, above);
    dvec4 c = c0 * r;
    double h = 1.0lf + sum4(c), dh = sum4(c * r);
    double gap = d1 - x;
    double B = dh * gap * gap;
    double A = h - B / gap;
    double q = A * d1 + B + w;
    double disc = max(0.0lf, q * q - 4.0lf * A * w * d1);
    double next = min(2.0lf * w * d1 / (q + sqrt(disc)), d1);
    x = next;
  }
  return x;
}

double texel_gain(int i, dvec3 camera, dvec3 light) {
  dvec3 p = texels[i].position.xyz, n = texels[i].normal.xyz;
  dvec3 wo = normalize(camera - p), wi = normalize(light - p);
  double co = dot(wo, n), ci = dot(wi, n);
  if (!(co > cos_max && ci > cos_max)) return 0.0lf;
  dvec4 beta = betas[i];
  // Lafortune gradient (planner/planner/src/brdf.cpp). The model is isotropic, so the tangential part
  // wi.x wo.x + wi.y wo.y of the local frame is wi.wo - cos(theta_i) cos(theta_o).
  double sxy = dot(wi, wo) - ci * co, sz = ci * co;
  double base = beta.y * sxy + beta.z * sz;
  dvec4 g = dvec4(1.0lf, 0.0lf, 0.0lf, 0.0lf);
  if (base > 0.0lf) {
    double lb = dlog(base);
    double lobe = dexp(beta.w * lb);
    double slope = beta.w * lobe / base;
    g = dvec4(1.0lf, slope * sxy, slope * sz, lobe * lb);
  }
  double rho = ci * co;

  // State: U, rank, samples, eigenvalues (ascending, exact 0 at or below the cut), eigenvectors
  // as columns of a row-major 4x4, so the column-major dmat4 read from them is V^T.
  int o = i * stride;
  double U = states[o];
  int k = int(states[o + 1]);
  dvec4 lam = dvec4(states[o + 3], states[o + 4], states[o + 5], states[o + 6]);
  dmat4 Vt = dmat4(states[o + 7], states[o + 8], states[o + 9], states[o + 10], states[o + 11], states[o + 12],
                   states[o + 13], states[o + 14], states[o + 15], states[o + 16], states[o + 17], states[o + 18],
                   states[o + 19], states[o + 20], states[o + 21], states[o + 22]);
  dvec4 z = Vt * g;
  dvec4 z2 = z * z;
  int nul = 4 - k;
  bvec4 range = greaterThanEqual(kLanes, ivec4(nul));
  double n2 = sum4(mix(z2, dvec4(0.0lf), range));
  dvec4 inv = mix(dvec4(0.0lf), 1.0lf / mix(dvec4(1.0lf), lam, range), range);  // 1/lambda on the range

  if (nul > 0 && rho * n2 > cut) {
    // Collapse the null space into its last direction (eigenvalue exactly 0) with weight n2.
    double t1 = root_offset(lam, mix(z2, dvec4(n2), equal(kLanes, ivec4(nul - 1))), nul - 1, rho);
    if (t1 > cut) {
      double after;
      if (norm_two != 0) {
        after = 1.0lf / t1;
      } else {
        double alpha = 1.0lf / (rho * n2) + sum4(z2 * inv) / n2;
        double q2 = sum4(z2 * inv * inv) / n2;
        after = sqrt(alpha * alpha + 2.0lf * q2 + sum4(inv * inv));
      }
      return U - (level[k + 1] + scale[k + 1] * after);
    }
  }
  if (k == 0) return 0.0lf;
  double shrink;
  if (norm_two != 0) {
    double d = root_offset(lam, z2, nul, rho);
    double l0 = pick(lam, nul);
    shrink = d / (l0 * (l0 + d));
  } else {
    dvec4 zi = mix(dvec4(0.0lf), z2, range) * inv;
    double sg = sum4(zi), u2 = sum4(zi * inv), ucu = sum4(zi * inv * inv), f2 = sum4(inv * inv);
    double cc = rho / (1.0lf + rho * sg);
    double drop = 2.0lf * cc * ucu - cc * cc * u2 * u2;
    double before = sqrt(f2), after = sqrt(max(0.0lf, f2 - drop));
    shrink = drop / (before + after);
  }
  return scale[k] * shrink;
}

void main() {
  int w = int(gl_GlobalInvocationID.x);
  int v = int(gl_WorkGroupID.y);
  uint lid = gl_LocalInvocationID.x;
  double gain = 0.0lf;
  if (w < words) {
    ivec4 s = views[v].slots;
    uint bits = reach[s.x * 2 * words + words + w] & reach[s.y * 2 * words + w];
    dvec3 camera = views[v].camera.xyz, light = views[v].light.xyz;
    while (bits != 0u) {
      int b = findLSB(bits);
      bits &= bits - 1u;
      gain += texel_gain(w * 32 + b, camera, light);
    }
  }
  sums[lid] = gain;
  barrier();
  for (uint half_size = 16u; half_size > 0u; half_size >>= 1u) {
    if (lid < half_size) sums[lid] += sums[lid + half_size];
    barrier();
  }
  if (lid == 0u) partials[v * groups + int(gl_WorkGroupID.x)] = sums[0];
}
