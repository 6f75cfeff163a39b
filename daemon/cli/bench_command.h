#pragma once
// `gonio bench`: the grid's lists as the command line gives them, and the progress on stderr.

#include <string>

#include "gonio/bench/bench.h"

namespace gonio::cli {

struct BenchCommand {
  bench::BenchOptions options;  // --mesh, --up, --material, --held-out, --atlas, --jobs, --out, --rig
  std::string strategies = "planner", views = "12", seeds = "1";  // comma-separated lists
};

// Runs the bench, prints its table, and returns 0 (1 where a cell failed). Throws
// base::ConfigError for a list or option that cannot run, naming the flag.
int run_bench(BenchCommand c);

}  // namespace gonio::cli
