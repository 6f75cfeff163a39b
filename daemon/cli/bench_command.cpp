#include "bench_command.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <sstream>

#include "gonio/base/errors.h"
#include "gonio/base/input.h"
#include "gonio/base/names.h"

namespace gonio::cli {

namespace {
std::vector<std::string> words(const std::string& list) {
  std::vector<std::string> out;
  std::istringstream in(list);
  for (std::string w; std::getline(in, w, ',');) out.push_back(w);
  return out;
}

template <class T>
std::vector<T> whole_numbers(const std::string& list, const std::string& flag) {
  std::vector<T> out;
  for (double v : base::parse_numbers(list, flag)) {
    if (!(v >= 0 && v <= 1e9) || v != std::floor(v))
      throw base::ConfigError(flag + ": " + std::to_string(v) + " is not a whole number in [0, 1e9]");
    out.push_back(static_cast<T>(v));
  }
  return out;
}

std::string duration(double seconds) {
  char s[32];
  const int t = static_cast<int>(seconds + 0.5);
  std::snprintf(s, sizeof s, t >= 3600 ? "%dh%02dm" : "%dm%02ds", t >= 3600 ? t / 3600 : t / 60,
                t >= 3600 ? t / 60 % 60 : t % 60);
  return s;
}
}  // namespace

int run_bench(BenchCommand c) {
  c.options.strategies.clear();
  for (const auto& w : words(c.strategies)) {
    try {
      c.options.strategies.push_back(base::parse_enum<planner::Strategy>(w));
    } catch (const std::invalid_argument& e) {
      throw base::ConfigError("--strategy " + std::string(e.what()));
    }
  }
  try {
    c.options.views = whole_numbers<int>(c.views, "--views");
    c.options.seeds = whole_numbers<std::uint64_t>(c.seeds, "--seeds");
  } catch (const std::invalid_argument& e) {
    throw base::ConfigError(e.what());
  }
  const bool tty = isatty(STDERR_FILENO);
  int failed = 0;
  const auto cells = bench::run_bench(c.options, [&](const bench::BenchProgress& p) {
    constexpr int kWidth = 30;
    const int filled = p.total ? kWidth * p.done / p.total : kWidth;
    std::fprintf(stderr, "%s[%s%s] %d/%d cells, %s, ETA %s%s", tty ? "\r" : "", std::string(filled, '#').c_str(),
                 std::string(kWidth - filled, '-').c_str(), p.done, p.total, duration(p.elapsed_seconds).c_str(),
                 duration(p.eta_seconds).c_str(), tty && p.done < p.total ? "" : "\n");
    if (p.last && !p.last->failure.empty()) {
      ++failed;
      std::fprintf(stderr, "%scell %s %s %d views seed %llu failed: %s\n", tty ? "\n" : "", p.last->material.c_str(),
                   std::string(base::enum_name(p.last->strategy)).c_str(), p.last->views,
                   static_cast<unsigned long long>(p.last->seed), p.last->failure.c_str());
    }
  });
  std::fputs(bench::bench_table(cells).c_str(), stdout);
  std::printf("wrote %s/bench.json and bench.png\n", c.options.out.c_str());
  return failed ? 1 : 0;
}

}  // namespace gonio::cli
