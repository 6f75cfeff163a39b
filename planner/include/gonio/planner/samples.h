#pragma once
// The samples one view adds: for every point the camera sees and the light lights, the BRDF
// gradient at the current estimate and the weight cos(theta_i) cos(theta_o). Shared by the
// evaluators, so the CPU and GPU commit views the same way.

#include <bit>
#include <cstddef>
#include <cstdint>

#include "gonio/planner/evaluator.h"

namespace gonio::planner {

// Calls fn(texel, g, w) for each texel whose bit is set in both `seen` (by the camera) and `lit`
// (by the light) among words [word_begin, word_end), and that faces both within cos_max.
template <typename Fn>
void for_each_sample(const PlanningSurface& s, const View& view, const TexelBits& seen, const TexelBits& lit,
                     double cos_max, std::size_t word_begin, std::size_t word_end, Fn&& fn) {
  const int L = s.model->parameter_count();
  const bool lafortune = dynamic_cast<const LafortuneModel*>(s.model.get()) != nullptr;
  double g[16];
  for (std::size_t w = word_begin; w < word_end; ++w) {
    std::uint64_t bits = seen[w] & lit[w];
    while (bits) {
      const std::size_t i = w * 64 + static_cast<std::size_t>(std::countr_zero(bits));
      bits &= bits - 1;
      const Texel& t = s.texels[i];
      const Eigen::Vector3d wo = (view.camera - t.position).normalized();
      const Eigen::Vector3d wi = (view.light - t.position).normalized();
      const double co = wo.dot(t.normal), ci = wi.dot(t.normal);
      if (!(co > cos_max && ci > cos_max)) continue;
      const Eigen::Vector3d li(wi.dot(t.tangent), wi.dot(t.bitangent), ci);
      const Eigen::Vector3d lo(wo.dot(t.tangent), wo.dot(t.bitangent), co);
      if (lafortune)
        LafortuneModel::lobe_gradient(&s.beta[i * L], li.x() * lo.x() + li.y() * lo.y(), ci * co, g);
      else
        s.model->gradient(&s.beta[i * L], li, lo, g);
      fn(i, static_cast<const double*>(g), ci * co);
    }
  }
}

}  // namespace gonio::planner
