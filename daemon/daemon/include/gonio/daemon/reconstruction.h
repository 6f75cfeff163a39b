#pragma once
// A scan's reconstruction (the processing step of docs/engine.md, "A run of a scan"): each committed view
// resampled from its files into the object's reconstruction atlas, the samples appended to
// <scan>/fit/<atlas>/samples.bin, the SVBRDF refitted (warm), and the results a user takes away
// written beside it (fit/results.h). goniod runs it after every view; `gonio fit` runs it on a
// journalled scan.

#include <filesystem>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "gonio/daemon/scan_engine.h"
#include "gonio/daemon/scan_spec.h"
#include "gonio/fit/fit.h"
#include "gonio/planner/plan.h"

namespace gonio::daemon {

// A view or a scan that cannot be fitted: missing or corrupt files, no calibration; what()
// names the file or view.
class ReconstructionError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ReconstructionOptions {
  int atlas = 512;     // reconstruction atlas, texels per side
  std::string folder;  // under <scan>/fit/; empty: the atlas's resolution
  // A chart atlas where the mesh has no usable UVs (maps that open cleanly in Blender); false:
  // the planner's own layout, texel for texel.
  bool charts = true;
  fit::FitOptions fit;
  fit::ResampleOptions resample;
  std::string validate() const;
};

class Reconstruction {
 public:
  // The scan's object on the reconstruction atlas; its samples so far from
  // <scan_dir>/fit/<atlas>/. Throws ReconstructionError.
  Reconstruction(const ScanSpec& spec, std::filesystem::path scan_dir, ReconstructionOptions options);
  ~Reconstruction();
  Reconstruction(const Reconstruction&) = delete;
  Reconstruction& operator=(const Reconstruction&) = delete;

  // Resamples committed view `index` from <scan_dir>/views/NNNN/ (view.json, radiance.exr) and
  // appends its samples; a view already sampled is left as it is. Throws ReconstructionError.
  fit::ResampleStats add_view(int index);
  // Every committed view not yet sampled; returns how many were added.
  int add_views();
  std::vector<int> sampled_views() const;

  // Fits all samples, warm from the previous fit, and writes the results.
  const fit::SvbrdfFit& refit();
  // A fit from nothing of the samples of views 0..view only, kept nowhere: the same samples
  // give the same fit, however the scan was interrupted (the planner's feedback).
  fit::SvbrdfFit fit_through(int view) const;
  const fit::SvbrdfFit& fit() const;
  const planner::PreparedObject& object() const;
  const std::filesystem::path& fit_dir() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The engine's processing step: a Reconstruction per scan, fed each committed view.
std::shared_ptr<ViewProcessor> make_fit_processor(const std::filesystem::path& state_dir,
                                                  ReconstructionOptions options);

}  // namespace gonio::daemon
