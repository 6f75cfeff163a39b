#pragma once
// The samples one view adds: for every point the camera sees and the light lights, the BRDF
// gradient at the current estimate and the weight cos(theta_i) cos(theta_o). Shared by the
// evaluators, so the CPU and GPU commit views the same way.

#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "gonio/planner/evaluator.h"

namespace gonio::planner {

// The unit direction from texel t towards (px, py, pz) in its local frame (tangent, bitangent,
// normal); returns its cosine to the normal, out[2].
inline double local_direction(const geometry::Texel& t, double px, double py, double pz, double out[3]) {
  const double x = px - t.position.x(), y = py - t.position.y(), z = pz - t.position.z();
  const double inv = 1.0 / std::sqrt(x * x + y * y + z * z);
  out[0] = inv * (x * t.tangent.x() + y * t.tangent.y() + z * t.tangent.z());
  out[1] = inv * (x * t.bitangent.x() + y * t.bitangent.y() + z * t.bitangent.z());
  out[2] = inv * (x * t.normal.x() + y * t.normal.y() + z * t.normal.z());
  return out[2];
}

// The BRDF's gradient at texel i for unit directions li (to the light) and lo (to the camera)
// in its local frame; the Lafortune lobe without the model's virtual call.
inline void sample_gradient(const PlanningSurface& s, bool lafortune, int L, std::size_t i, const double* li,
                            const double* lo, double* g) {
  if (lafortune)
    LafortuneModel::lobe_gradient(&s.beta[i * 4], li[0] * lo[0] + li[1] * lo[1], li[2] * lo[2], g);
  else
    s.model->gradient(&s.beta[i * L], Eigen::Vector3d(li[0], li[1], li[2]), Eigen::Vector3d(lo[0], lo[1], lo[2]), g);
}

// Calls fn(texel, g, w) for each texel whose bit is set in both `seen` (by the camera) and `lit`
// (by the light) among words [word_begin, word_end), and that faces both within cos_max, in
// texel order. A word's texels go through each stage (directions, gradients, fn) together, so
// that the long divide/sqrt/log chains of neighbouring texels overlap.
// prefetch(texel) is called for each of a word's texels before any of them is sampled (for the
// caller to prefetch what fn will read).
template <typename Fn, typename Prefetch>
void for_each_sample(const PlanningSurface& s, const View& view, const geometry::TexelBits& seen,
                     const geometry::TexelBits& lit, double cos_max, std::size_t word_begin, std::size_t word_end,
                     Fn&& fn, Prefetch&& prefetch) {
  const int L = s.model->parameter_count();
  const bool lafortune = dynamic_cast<const LafortuneModel*>(s.model.get()) != nullptr;
  const double cx = view.camera.x(), cy = view.camera.y(), cz = view.camera.z();
  const double lx = view.light.x(), ly = view.light.y(), lz = view.light.z();
  std::size_t index[64];
  // Per texel of the word: lit and viewed directions in the local frame, weight.
  double li[64][3], lo[64][3], weight[64];
  double g[64 * 16];
  for (std::size_t w = word_begin; w < word_end; ++w) {
    std::uint64_t bits = seen[w] & lit[w];
    if (!bits) continue;
    int n = 0;
    while (bits) {
      const std::size_t i = w * 64 + static_cast<std::size_t>(std::countr_zero(bits));
      index[n++] = i;
      bits &= bits - 1;
      const char* t = reinterpret_cast<const char*>(&s.texels[i]);
      __builtin_prefetch(t);
      __builtin_prefetch(t + sizeof(geometry::Texel) - 1);
      __builtin_prefetch(&s.beta[i * L]);
      prefetch(i);
    }
    int kept = 0;
    for (int j = 0; j < n; ++j) {
      const geometry::Texel& t = s.texels[index[j]];
      const double co = local_direction(t, cx, cy, cz, lo[kept]);
      const double ci = local_direction(t, lx, ly, lz, li[kept]);
      if (!(co > cos_max && ci > cos_max)) continue;
      index[kept] = index[j];
      weight[kept] = ci * co;
      ++kept;
    }
    for (int j = 0; j < kept; ++j) sample_gradient(s, lafortune, L, index[j], li[j], lo[j], &g[j * L]);
    for (int j = 0; j < kept; ++j) fn(index[j], static_cast<const double*>(&g[j * L]), weight[j]);
  }
}

template <typename Fn>
void for_each_sample(const PlanningSurface& s, const View& view, const geometry::TexelBits& seen,
                     const geometry::TexelBits& lit, double cos_max, std::size_t word_begin, std::size_t word_end,
                     Fn&& fn) {
  for_each_sample(s, view, seen, lit, cos_max, word_begin, word_end, fn, [](std::size_t) {});
}

}  // namespace gonio::planner
