#pragma once
// How well gonio measures a material it was not built around: a grid of simulated scans (the
// same engine, simulator and fit as `goniod --sim`), each fitted and re-rendered at held-out
// (camera, light) pairs that no scan took, against the simulator's truth and against the best
// the fit's model can do on that truth (its floor). `gonio bench` is a thin front to this.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "gonio/geometry/object.h"
#include "gonio/planner/search.h"

namespace gonio::sim {
class SceneMaterial;
}

namespace gonio::bench {

struct BenchOptions {
  std::filesystem::path rig_file;  // the simulated rig (config/sim.toml)
  std::string mesh = "torus";      // sphere, torus or a mesh file
  geometry::UpAxis up = geometry::UpAxis::z;
  std::vector<std::string> materials;  // specs (sim::material_from_spec)
  std::vector<planner::Strategy> strategies{planner::Strategy::planner};
  std::vector<int> views{12};
  std::vector<std::uint64_t> seeds{1};
  int held_out = 16;  // held-out (camera, light) pairs, the same for every cell
  std::uint64_t held_out_seed = 1;
  int atlas = 128;           // the reconstruction atlas, texels per side
  int jobs = 1;              // cells at once
  double time_scale = 40.0;  // the simulated rig's seconds per wall-clock second
  bool keep_scans = false;   // leave each cell's scan and fit under out/cells/
  // An RGB16 camera in place of the rig file's (Mono16 in config/sim.toml): a coloured truth is
  // then fitted and compared per channel, not as its channels' mean.
  bool colour = false;
  std::filesystem::path out;  // bench.json, bench.png and one folder per cell
  // Empty where the options can run; otherwise what is wrong, naming the option.
  std::string validate() const;
};

// The fit's BRDF against the truth's in the mirror direction at one incidence.
struct MirrorError {
  double degrees = 0;
  double truth = 0, fit = 0;  // 1/sr, the medians over texels fitted on their own, the channels' mean
  double error = 0;           // the median over those texels of fit / truth - 1
};

struct Cell {
  std::string material;  // its spec
  planner::Strategy strategy = planner::Strategy::planner;
  int views = 0;
  std::uint64_t seed = 1;
  // Held-out re-render RMSE over the mean radiance: every valid pixel (texels the scan left
  // unfitted at the planner's default), and only pixels on texels fitted on their own; the
  // floor's on the same.
  double error_all = 0, error_fitted = 0, floor_all = 0, floor_fitted = 0;
  std::size_t pixels = 0;    // valid held-out pixels
  double fitted_share = 0;   // texels fitted on their own
  double through_share = 0;  // texels fitted through their cluster (fewer samples)
  // Relative rho_d errors over texels fitted on their own (in colour, each texel's worst
  // channel); -1 where the truth has no constant term.
  double rho_median = -1, rho_p90 = -1;
  std::vector<MirrorError> mirror;  // at 10, 30, 50 and 65 degrees
  std::size_t clusters = 0;
  int channels = 1;       // the fit's: 3 with a colour camera
  double lobe_n = 0;      // the largest cluster's first lobe's exponent
  std::size_t lobes = 0;  // the largest cluster's lobes
  double motion_seconds = 0, capture_seconds = 0, fit_seconds = 0;
  std::string failure;  // a cell that did not complete: why
  double scan_seconds() const { return motion_seconds + capture_seconds + fit_seconds; }
};

struct BenchProgress {
  int done = 0, total = 0;
  double elapsed_seconds = 0, eta_seconds = 0;
  const Cell* last = nullptr;
};

// Runs every cell (materials x strategies x views x seeds) and writes bench.json and bench.png
// under options.out. Throws base::ConfigError for options or a material spec that cannot run;
// a cell that fails is reported in its `failure`, the others run on.
std::vector<Cell> run_bench(const BenchOptions& options,
                            const std::function<void(const BenchProgress&)>& progress = {});

// The table `gonio bench` prints: one row per material, strategy and view count, the seeds'
// means — the held-out error on every valid pixel (and its seeds' range) and the floor there, the
// same on fitted texels' pixels and their ratio, the share of texels fitted, the median rho_d
// error, the worst mirror-direction error (10-65 degrees), the clusters, the largest
// cluster's exponent and the scan's seconds.
std::string bench_table(const std::vector<Cell>& cells);

}  // namespace gonio::bench
