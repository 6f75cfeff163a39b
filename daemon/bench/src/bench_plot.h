#pragma once
// bench.png: per material, the held-out error against views (each strategy's mean over the
// seeds, their spread as bars, the model's floor dashed) and against the scan's seconds (every
// cell a dot).

#include <string>
#include <vector>

#include "gonio/bench/bench.h"

namespace gonio::bench {

// Throws std::runtime_error where the file cannot be written.
void write_bench_png(const std::string& path, const std::vector<Cell>& cells);

}  // namespace gonio::bench
