#pragma once
// The planner's objective evaluated on the GPU (Lensch et al. 2003, section 7): atlas, BRDF
// estimate and per-point state resident in GPU buffers; one depth map rendered per candidate
// position and turned into that position's reach (a bit per texel), cached per position; a
// compute pass per batch of candidates sums the per-texel gains on the GPU, so only one number
// per candidate comes back.

#include <memory>
#include <string>
#include <string_view>

#include "gonio/planner/evaluator.h"

namespace gonio::gpu {

// Makes its own headless GL context, current on the calling thread: that thread owns the
// evaluator and is the only one that may call it. Supports 4-parameter models and the
// spatially varying objective; throws GpuError otherwise or when no context can be made.
std::unique_ptr<planner::Evaluator> make_gpu_evaluator(planner::PlanningSurface surface,
                                                       const planner::EvaluatorOptions& options);

// automatic: a graphics card where one can be used, else the CPU (a software rasteriser is slower
// than the CPU evaluator, so automatic does not pick it; gpu does). `note`, if given, says which
// was used and, for automatic falling back, why. Throws GpuError for gpu where no GL context can
// be made.
std::unique_ptr<planner::Evaluator> make_evaluator(planner::EvaluatorKind kind, planner::PlanningSurface surface,
                                                   const planner::EvaluatorOptions& options,
                                                   std::string* note = nullptr);

}  // namespace gonio::gpu
