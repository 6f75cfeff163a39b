// Planning on real meshes: Debian's Stanford bunny (opencv-doc's bunny.ply, the scan's coarsest
// level: 3,851 faces, 3,837 kept, no UVs, so the planner samples its own atlas), and bigger meshes
// made from it by 1-to-4 midpoint subdivision (2 levels: 61k triangles, the full scan's size;
// 4 levels: 982k), written as binary PLY and loaded back like any file. Each case runs in a
// process of its own, so that its peak memory is its own:
//
//   build/tests/bench/mesh_bench SUBDIVISIONS ATLAS [rays|depth-maps]
//   for c in "0 128" "0 512" "2 128" "2 512" "4 128"; do build/tests/bench/mesh_bench $c; done
//   build/tests/bench/mesh_bench quality [SEEDS]  # chosen views, rays against depth maps (3 seeds)
//
// `depth-maps` plans with shadow-mapped visibility instead of rays (the default before rays),
// for comparison in the same build. Times are wall clock on all hardware threads; a planned
// view is the discrete search (48 positions, 2256 pairs) plus 100 Nelder-Mead evaluations.

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <unordered_map>
#include <vector>

#include "gonio/planner/brdf.h"
#include "gonio/planner/plan.h"
#include "gonio/planner/search.h"

namespace gp = gonio::planner;

namespace {

const char* kBunny = "/usr/share/doc/opencv-doc/examples/viz/data/bunny.ply";
const char* kDuck = GONIO_TEST_DATA_DIR "/duck.obj";

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

double peak_mib() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

// Each triangle into four through its edges' midpoints, shared between neighbours.
gonio::geometry::Mesh subdivide(const gonio::geometry::Mesh& in) {
  gonio::geometry::Mesh out;
  out.positions = in.positions;
  std::unordered_map<std::uint64_t, int> midpoint;
  midpoint.reserve(in.triangles.size() * 2);
  auto mid = [&](int a, int b) {
    const std::uint64_t key = (std::uint64_t(std::min(a, b)) << 32) | std::uint32_t(std::max(a, b));
    auto [it, fresh] = midpoint.try_emplace(key, static_cast<int>(out.positions.size()));
    if (fresh) out.positions.push_back(0.5 * (in.positions[a] + in.positions[b]));
    return it->second;
  };
  out.triangles.reserve(4 * in.triangles.size());
  for (const auto& t : in.triangles) {
    const int ab = mid(t[0], t[1]), bc = mid(t[1], t[2]), ca = mid(t[2], t[0]);
    out.triangles.push_back({t[0], ab, ca});
    out.triangles.push_back({ab, t[1], bc});
    out.triangles.push_back({ca, bc, t[2]});
    out.triangles.push_back({ab, bc, ca});
  }
  return out;
}

void write_binary_ply(const gonio::geometry::Mesh& m, const std::filesystem::path& path) {
  std::ofstream f(path, std::ios::binary);
  f << "ply\nformat binary_little_endian 1.0\nelement vertex " << m.positions.size()
    << "\nproperty float x\nproperty float y\nproperty float z\nelement face " << m.triangles.size()
    << "\nproperty list uchar int vertex_indices\nend_header\n";
  for (const auto& p : m.positions) {
    const float v[3] = {float(p.x()), float(p.y()), float(p.z())};
    f.write(reinterpret_cast<const char*>(v), sizeof v);
  }
  for (const auto& t : m.triangles) {
    const unsigned char n = 3;
    f.write(reinterpret_cast<const char*>(&n), 1);
    f.write(reinterpret_cast<const char*>(t.data()), 3 * sizeof(int));
  }
  if (!f) throw std::runtime_error("could not write " + path.string());
}

gonio::geometry::Mesh load_bunny() {
  if (!std::filesystem::exists(kBunny)) {
    std::fprintf(stderr, "no %s: install Debian's opencv-doc (.ci/install-deps)\n", kBunny);
    std::exit(2);
  }
  gonio::geometry::Mesh m = gonio::geometry::load_mesh(kBunny);
  gonio::geometry::orient_mesh(m, gonio::geometry::UpAxis::y, 0.0);  // the Stanford scan has y up
  return m;
}

std::shared_ptr<const gp::ElevationLimits> everywhere() {
  return std::make_shared<gp::ElevationLimits>(-1.5707963, 1.5707963, 5.0 * 3.14159265 / 180);
}

const char* name_of(gp::VisibilityMethod v) {
  return v == gp::VisibilityMethod::rays ? "rays" : "depth maps";
}

// Load the mesh (made and written first where subdivided), prepare it, plan the first view;
// then plan 3 views after 8 committed views of the uniform baseline (a mix of ranks, as
// planner_bench).
int run_case(int subdivisions, int resolution, gp::VisibilityMethod visibility) {
  std::filesystem::path made;
  if (subdivisions > 0) {
    // Made before the clock starts: loading the file is what is timed.
    gonio::geometry::Mesh m = load_bunny();
    for (int k = 0; k < subdivisions; ++k) m = subdivide(m);
    made = std::filesystem::temp_directory_path() / ("gonio-mesh-bench-" + std::to_string(::getpid()) + ".ply");
    write_binary_ply(m, made);
  }
  const double peak_before = peak_mib();
  const auto t0 = std::chrono::steady_clock::now();
  gonio::geometry::Mesh mesh = subdivisions > 0 ? gonio::geometry::load_mesh(made) : load_bunny();
  if (subdivisions > 0) {
    gonio::geometry::orient_mesh(mesh, gonio::geometry::UpAxis::y, 0.0);
    std::filesystem::remove(made);
  }
  const double t_load = seconds_since(t0);
  const std::size_t triangles = mesh.triangles.size();
  auto t = std::chrono::steady_clock::now();
  gp::PreparedObject o = gp::prepare_object(std::move(mesh), {.resolution = resolution},
                                            std::make_shared<gp::LafortuneModel>(), gp::kPaperBeta, visibility);
  auto ev = gp::make_cpu_evaluator(o.surface, {});
  const double t_prepare = seconds_since(t);
  gp::SearchOptions so;
  auto planner = gp::make_strategy(gp::Strategy::planner, so, everywhere());
  t = std::chrono::steady_clock::now();
  const auto first = planner->next(*ev);
  const double t_first = seconds_since(t);
  const double t_total = seconds_since(t0);
  ev->commit(first->view);

  gp::SearchOptions uo;
  uo.views = 8;
  auto uniform = gp::make_strategy(gp::Strategy::uniform, uo, everywhere());
  gp::plan_views(*ev, *uniform, 8);
  std::vector<double> later;
  std::size_t evaluations = 0;
  for (int v = 0; v < 3; ++v) {
    t = std::chrono::steady_clock::now();
    const auto p = planner->next(*ev);
    later.push_back(seconds_since(t));
    evaluations = p->evaluations;
    ev->commit(p->view);
  }
  std::sort(later.begin(), later.end());
  std::printf("bunny, %d subdivisions, %s: %zu triangles, %d² atlas, %zu texels (%s)\n", subdivisions,
              name_of(visibility), triangles, resolution, o.atlas.texels.size(), o.atlas.source.c_str());
  std::printf("  load %.3f s, atlas + visibility + evaluator %.3f s, first view %.3f s: %.3f s in all\n", t_load,
              t_prepare, t_first, t_total);
  std::printf("  a planned view after 9 committed (%zu candidates): median %.3f s, min %.3f s of 3\n", evaluations,
              later[1], later[0]);
  std::printf("  peak memory %.0f MiB (%.0f MiB before loading)\n", peak_mib(), peak_before);
  return 0;
}

struct Outcome {
  double mean_rank = 0, median_log10 = 0;
};

// The state after replaying `views` on the mesh with the given visibility.
Outcome judge(const gonio::geometry::Mesh& mesh, gp::VisibilityMethod visibility, const std::vector<gp::View>& views) {
  const gp::PreparedObject o =
      gp::prepare_object(mesh, {.resolution = 128}, std::make_shared<gp::LafortuneModel>(), gp::kPaperBeta, visibility);
  auto ev = gp::make_cpu_evaluator(o.surface, {});
  const auto records = gp::replay_views(*ev, views);
  return {records.back().metrics.mean_rank, records.back().metrics.median_log10_cov};
}

// 20 planned views on the mesh with the given visibility.
std::vector<gp::View> plan_20(const gonio::geometry::Mesh& mesh, gp::VisibilityMethod visibility, std::uint64_t seed) {
  const gp::PreparedObject o =
      gp::prepare_object(mesh, {.resolution = 128}, std::make_shared<gp::LafortuneModel>(), gp::kPaperBeta, visibility);
  auto ev = gp::make_cpu_evaluator(o.surface, {});
  gp::SearchOptions so;
  so.seed = seed;
  so.views = 20;
  auto planner = gp::make_strategy(gp::Strategy::planner, so, everywhere());
  std::vector<gp::View> views;
  for (const auto& r : gp::plan_views(*ev, *planner, 20)) views.push_back(r.view);
  return views;
}

// Views planned with depth maps and with rays, each judged under both.
int run_quality(int seeds) {
  gonio::geometry::Mesh duck = gonio::geometry::load_mesh(kDuck);
  gonio::geometry::orient_mesh(duck, gonio::geometry::UpAxis::y, 0.0);
  const std::pair<const char*, gonio::geometry::Mesh> meshes[] = {{"bunny", load_bunny()}, {"duck", std::move(duck)}};
  using V = gp::VisibilityMethod;
  std::printf("20 planned views at 128²: mean rank / median log10 U, judged under rays | under depth maps\n");
  for (const auto& [name, mesh] : meshes)
    for (int seed = 1; seed <= seeds; ++seed) {
      std::printf("%-6s seed %d:", name, seed);
      for (V v : {V::depth_maps, V::rays}) {
        const auto views = plan_20(mesh, v, static_cast<std::uint64_t>(seed));
        const Outcome r = judge(mesh, V::rays, views), d = judge(mesh, V::depth_maps, views);
        std::printf("  planned with %-10s %.3f / %.3f | %.3f / %.3f", name_of(v), r.mean_rank, r.median_log10,
                    d.mean_rank, d.median_log10);
      }
      std::printf("\n");
      std::fflush(stdout);
    }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string first = argc > 1 ? argv[1] : "";
  if (first == "quality") return run_quality(argc > 2 ? std::max(1, std::atoi(argv[2])) : 3);
  const int subdivisions = argc > 2 ? std::atoi(argv[1]) : -1;
  const int resolution = argc > 2 ? std::atoi(argv[2]) : 0;
  const std::string vis = argc > 3 ? argv[3] : "rays";
  if (subdivisions < 0 || subdivisions > 5 || resolution < 16 || resolution > 2048 ||
      (vis != "rays" && vis != "depth-maps")) {
    std::fprintf(stderr,
                 "usage: mesh_bench SUBDIVISIONS(0-5) ATLAS(16-2048) [rays|depth-maps] | mesh_bench quality [SEEDS]\n");
    return 2;
  }
  return run_case(subdivisions, resolution,
                  vis == "rays" ? gp::VisibilityMethod::rays : gp::VisibilityMethod::depth_maps);
}
