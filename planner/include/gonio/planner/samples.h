#pragma once
// The samples one view adds: for every point the camera sees and the light lights, the BRDF
// gradient at the current estimate and the weight cos(theta_i) cos(theta_o). Shared by the
// evaluators, so the CPU and GPU commit views the same way.

#include <bit>
#include <cstddef>
#include <cmath>
#include <cstdint>

#include "gonio/planner/evaluator.h"

namespace gonio::planner {

// Calls fn(texel, g, w) for each texel whose bit is set in both `seen` (by the camera) and `lit`
// (by the light) among words [word_begin, word_end), and that faces both within cos_max, in
// texel order. A word's texels go through each stage (directions, gradients, fn) together, so
// that the long divide/sqrt/log chains of neighbouring texels overlap.
// prefetch(texel) is called for each of a word's texels before any of them is sampled (for the
// caller to prefetch what fn will read).
template <typename Fn, typename Prefetch>
void for_each_sample(const PlanningSurface& s, const View& view, const TexelBits& seen, const TexelBits& lit,
                     double cos_max, std::size_t word_begin, std::size_t word_end, Fn&& fn,
                     Prefetch&& prefetch) {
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
      __builtin_prefetch(t + sizeof(Texel) - 1);
      __builtin_prefetch(&s.beta[i * L]);
      prefetch(i);
    }
    int kept = 0;
    for (int j = 0; j < n; ++j) {
      const Texel& t = s.texels[index[j]];
      const double ox = cx - t.position.x(), oy = cy - t.position.y(), oz = cz - t.position.z();
      const double ix = lx - t.position.x(), iy = ly - t.position.y(), iz = lz - t.position.z();
      const double so = 1.0 / std::sqrt(ox * ox + oy * oy + oz * oz);
      const double si = 1.0 / std::sqrt(ix * ix + iy * iy + iz * iz);
      const double co = so * (ox * t.normal.x() + oy * t.normal.y() + oz * t.normal.z());
      const double ci = si * (ix * t.normal.x() + iy * t.normal.y() + iz * t.normal.z());
      if (!(co > cos_max && ci > cos_max)) continue;
      index[kept] = index[j];
      li[kept][0] = si * (ix * t.tangent.x() + iy * t.tangent.y() + iz * t.tangent.z());
      li[kept][1] = si * (ix * t.bitangent.x() + iy * t.bitangent.y() + iz * t.bitangent.z());
      li[kept][2] = ci;
      lo[kept][0] = so * (ox * t.tangent.x() + oy * t.tangent.y() + oz * t.tangent.z());
      lo[kept][1] = so * (ox * t.bitangent.x() + oy * t.bitangent.y() + oz * t.bitangent.z());
      lo[kept][2] = co;
      weight[kept] = ci * co;
      ++kept;
    }
    if (lafortune) {
      for (int j = 0; j < kept; ++j)
        LafortuneModel::lobe_gradient(&s.beta[index[j] * 4], li[j][0] * lo[j][0] + li[j][1] * lo[j][1],
                                      li[j][2] * lo[j][2], &g[j * L]);
    } else {
      for (int j = 0; j < kept; ++j)
        s.model->gradient(&s.beta[index[j] * L], Eigen::Vector3d(li[j][0], li[j][1], li[j][2]),
                          Eigen::Vector3d(lo[j][0], lo[j][1], lo[j][2]), &g[j * L]);
    }
    for (int j = 0; j < kept; ++j) fn(index[j], static_cast<const double*>(&g[j * L]), weight[j]);
  }
}

template <typename Fn>
void for_each_sample(const PlanningSurface& s, const View& view, const TexelBits& seen, const TexelBits& lit,
                     double cos_max, std::size_t word_begin, std::size_t word_end, Fn&& fn) {
  for_each_sample(s, view, seen, lit, cos_max, word_begin, word_end, fn, [](std::size_t) {});
}

}  // namespace gonio::planner
