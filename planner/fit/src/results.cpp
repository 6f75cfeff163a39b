#include "gonio/fit/results.h"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "gonio/base/input.h"
#include "gonio/fit/image_files.h"
#include "gonio/fit/report_plot.h"
#include "gonio/fit/uncertainty_png.h"
#include "gonio/planner/brdf.h"
#include "gonio/planner/uncertainty.h"

namespace gonio::fit {

namespace fs = std::filesystem;
namespace gp = gonio::planner;

namespace {

// Gutters: atlas pixels without a texel take a neighbouring texel's values, two pixels deep, so
// a renderer's lookup near a triangle's edge (Blender's, the renderer's) does not fall off it.
template <typename T>
void dilate(std::vector<T>& image, int R, int channels, const std::vector<int>& texel_at) {
  std::vector<char> filled(texel_at.size());
  for (std::size_t i = 0; i < filled.size(); ++i) filled[i] = texel_at[i] >= 0;
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<char> next = filled;
    for (int y = 0; y < R; ++y)
      for (int x = 0; x < R; ++x) {
        const std::size_t i = static_cast<std::size_t>(y) * R + x;
        for (int d = 0; d < 8 && !next[i] && !filled[i]; ++d) {
          static constexpr int dx[8] = {1, -1, 0, 0, 1, -1, 1, -1}, dy[8] = {0, 0, 1, -1, 1, 1, -1, -1};
          const int nx = x + dx[d], ny = y + dy[d];
          if (nx < 0 || ny < 0 || nx >= R || ny >= R) continue;
          const std::size_t j = static_cast<std::size_t>(ny) * R + nx;
          if (!filled[j]) continue;
          for (int c = 0; c < channels; ++c) image[i * channels + c] = image[j * channels + c];
          next[i] = 1;
        }
      }
    filled = std::move(next);
  }
}

// The results of one fit, each written beside its file (NAME.tmp) and renamed over it only once
// every one is written, report.json last: a writer killed while writing (a batch task cancelled)
// leaves the previous results whole, and a reader never sees half a file.
class StagedFiles {
 public:
  template <typename Write>
  void add(const fs::path& path, Write&& write) {
    const fs::path tmp = path.string() + suffix_;  // this process's own: two writers never share one
    write(tmp);
    staged_.push_back(path);
  }
  void commit() {
    for (const auto& p : staged_) fs::rename(p.string() + suffix_, p);
    staged_.clear();
  }

 private:
  const std::string suffix_ = ".tmp." + std::to_string(::getpid());
  std::vector<fs::path> staged_;
};

// The mesh in the scan's length unit with the atlas's UVs, for Blender and the like.
void write_mesh(StagedFiles& files, const std::filesystem::path& dir, const planner::PreparedObject& object) {
  const geometry::Mesh& m = object.mesh;
  const double scale = object.radius;  // back to the mesh file's units
  files.add(dir / "object.mtl", [&](const fs::path& p) {
    std::ofstream out(p);
    out << "# gonio: the fitted diffuse colour (svbrdf.exr holds every parameter)\nnewmtl gonio_fit\nKd 1 1 1\nKs 0 "
           "0 0\nmap_Kd diffuse.png\n";
    if (!out) throw std::runtime_error("cannot write " + p.string());
  });
  files.add(dir / "object.obj", [&](const fs::path& p) {
    std::ofstream out(p);
    out << "# gonio: the scanned object with its reconstruction atlas\nmtllib object.mtl\nusemtl gonio_fit\n";
    for (const auto& v : m.positions)
      out << "v " << v.x() * scale << ' ' << v.y() * scale << ' ' << v.z() * scale << '\n';
    for (const auto& uv : object.atlas.corner_uv) out << "vt " << uv.x() << ' ' << 1.0f - uv.y() << '\n';
    for (std::size_t t = 0; t < m.triangles.size(); ++t) {
      out << 'f';
      for (int c = 0; c < 3; ++c) out << ' ' << m.triangles[t][c] + 1 << '/' << 3 * t + c + 1;
      out << '\n';
    }
    if (!out) throw std::runtime_error("cannot write " + p.string());
  });
}

}  // namespace

void write_results(const std::filesystem::path& dir, const planner::PreparedObject& object, const SvbrdfFit& f,
                   const SampleSet& samples, std::span<const double> prior,
                   const std::function<PlannedMetrics(int view)>& planned_metrics) {
  const int R = object.atlas.resolution, C = f.channels;
  const std::size_t n = static_cast<std::size_t>(R) * R;
  StagedFiles files;
  // Per texel: the diffuse colour, each lobe's c_xy, c_z and N with its weight folded in (the
  // first as "c_xy", "c_z", "N"; a second and third, where a cluster has them, as "lobe2.c_xy"
  // and so on, 0 where a texel's cluster has fewer), and how it was fitted.
  const std::size_t L = std::max<std::size_t>(1, f.max_lobes());
  const int fitted_plane = C + 3 * static_cast<int>(L);
  std::vector<std::vector<float>> planes(fitted_plane + 1, std::vector<float>(n, 0.0f));
  std::vector<std::uint8_t> png(n * 3, 0);
  for (std::size_t i = 0; i < object.atlas.texels.size(); ++i) {
    if (!f.is_fitted(i)) continue;
    const geometry::Texel& t = object.atlas.texels[i];
    const std::size_t p = static_cast<std::size_t>(t.y) * R + t.x;
    for (int c = 0; c < C; ++c) planes[c][p] = static_cast<float>(f.rho(i, c));
    for (std::size_t j = 0; j < L; ++j) {
      const auto b = f.beta(i, j);
      for (int k = 0; k < 3; ++k) planes[C + 3 * j + k][p] = static_cast<float>(b[1 + k]);
    }
    planes[fitted_plane][p] = f.fitted_alone(i) ? 1.0f : 0.5f;  // fitted alone, through its cluster (0: not at all)
    for (int c = 0; c < 3; ++c) {
      const double rho = f.rho(i, C == 3 ? c : 0);
      png[3 * p + c] = static_cast<std::uint8_t>(std::lround(255.0 * std::pow(std::clamp(rho, 0.0, 1.0), 1 / 2.2)));
    }
  }
  for (int k = 0; k < fitted_plane; ++k) dilate(planes[k], R, 1, object.atlas.texel_at);
  dilate(png, R, 3, object.atlas.texel_at);
  std::vector<std::string> names =
      C == 3 ? std::vector<std::string>{"rho_d.R", "rho_d.G", "rho_d.B"} : std::vector<std::string>{"rho_d.Y"};
  for (std::size_t j = 0; j < L; ++j)
    for (const char* k : {"c_xy", "c_z", "N"}) names.push_back(j == 0 ? k : "lobe" + std::to_string(j + 1) + "." + k);
  names.emplace_back("fitted");
  std::vector<std::pair<std::string, const float*>> channels;
  for (std::size_t k = 0; k < names.size(); ++k) channels.emplace_back(names[k], planes[k].data());
  files.add(dir / "svbrdf.exr", [&](const fs::path& p) { write_exr(p.string(), R, R, channels); });
  files.add(dir / "diffuse.png", [&](const fs::path& p) { write_png(p.string(), R, R, 3, 8, png.data()); });
  // How each texel was fitted: green on its own, amber through its cluster, grey not at all;
  // white where the atlas has no surface (as in rank.png).
  std::vector<std::uint8_t> how(n * 3, 255);
  for (std::size_t i = 0; i < object.atlas.texels.size(); ++i) {
    static constexpr std::uint8_t kColour[3][3] = {{80, 80, 80}, {230, 160, 40}, {40, 160, 70}};
    const std::size_t p = static_cast<std::size_t>(object.atlas.texels[i].y) * R + object.atlas.texels[i].x;
    const auto& c = kColour[static_cast<int>(f.how[i])];
    std::copy(c, c + 3, &how[3 * p]);
  }
  files.add(dir / "fitted.png", [&](const fs::path& p) { write_png(p.string(), R, R, 3, 8, how.data()); });
  write_mesh(files, dir, object);

  // What the samples say of each texel's parameters: H = sum of w g g^T at the fitted beta, as
  // the planner counts it, but from the samples actually taken, each with the weight the fit
  // gives it (less where its lookup was uncertain).
  const gp::LafortuneModel model;
  const std::vector<double> beta = f.planner_beta(prior);
  gp::UncertaintyField field(object.atlas.texels.size(), 4, {});
  double g[4];
  for (const Sample& smp : samples.samples) {
    const Eigen::Vector3d wi(smp.wi[0], smp.wi[1], smp.wi[2]), wo(smp.wo[0], smp.wo[1], smp.wo[2]);
    model.gradient(&beta[4 * smp.texel], wi, wo, g);
    field.add_sample(smp.texel, g, smp.weight);
  }
  files.add(dir / "uncertainty.png",
            [&](const fs::path& p) { write_uncertainty_png(p.string(), object.atlas, field); });
  std::vector<std::uint8_t> rank(n, 255);
  std::array<std::size_t, 5> at_rank{};
  for (std::size_t i = 0; i < object.atlas.texels.size(); ++i) {
    const geometry::Texel& t = object.atlas.texels[i];
    const int k = field.rank(i);
    rank[static_cast<std::size_t>(t.y) * R + t.x] =
        static_cast<std::uint8_t>(k * 255 / 4 * 3 / 4);  // 0 .. 191; white: no surface
    ++at_rank[static_cast<std::size_t>(k)];
  }
  files.add(dir / "rank.png", [&](const fs::path& p) { write_png(p.string(), R, R, 1, 8, rank.data()); });
  std::vector<double> rank_fraction;
  for (auto c : at_rank)
    rank_fraction.push_back(static_cast<double>(c) / std::max<std::size_t>(1, object.atlas.texels.size()));

  nlohmann::json clusters = nlohmann::json::array();
  for (const auto& c : f.clusters) {
    nlohmann::json lobes = nlohmann::json::array();
    for (const Lobe& l : c.lobes) lobes.push_back({{"c_xy", l.c_xy}, {"c_z", l.c_z}, {"N", l.n}});
    clusters.push_back({{"diffuse", c.diffuse},
                        {"lobes", lobes},
                        {"texels", c.texels},
                        // Where its last cold fit began, and whether its lobe lost the samples' highlight.
                        {"start", {{"c_xy", c.start.c_xy}, {"c_z", c.start.c_z}, {"N", c.start.n}}},
                        {"lost", c.lost}});
  }
  // Per view: how well the fit renders its samples (RMS of model - value over their mean, on
  // fitted texels), and what the planner expected of the surface after it (its view.json).
  nlohmann::json per_view = nlohmann::json::array();
  std::vector<double> residual, median_log_cov;
  std::vector<std::vector<double>> rank_over_views(5);
  for (std::size_t k = 0; k < samples.views.size(); ++k) {
    double se = 0, sum = 0;
    std::size_t terms = 0;
    for (const Sample& smp : samples.of_view(k)) {
      if (!f.is_fitted(smp.texel)) continue;
      for (int c = 0; c < C; ++c) {
        se += std::pow(f.value(smp.texel, c, smp.wi, smp.wo) - smp.value[c], 2);
        sum += smp.value[c];
        ++terms;
      }
    }
    const double r = terms > 0 && sum > 0 ? std::sqrt(se / double(terms)) / (sum / double(terms)) : std::nan("");
    residual.push_back(r);
    nlohmann::json entry = {{"view", samples.views[k]}, {"samples", samples.of_view(k).size()}};
    if (std::isfinite(r)) entry["residual"] = r;
    per_view.push_back(entry);
    const PlannedMetrics& planned = planned_metrics(samples.views[k]);
    median_log_cov.push_back(planned.median_log10_cov);
    for (std::size_t q = 0; q < 5; ++q)
      rank_over_views[q].push_back(q < planned.rank_fraction.size() ? planned.rank_fraction[q] : std::nan(""));
  }
  const double nan = std::nan("");
  files.add(dir / "report.png", [&](const fs::path& p) {
    write_report_png(p.string(),
                     {{"rank shares, planned: 0 grey, 1 blue, 2 green, 3 orange, 4 purple", rank_over_views, 0.0, 1.0},
                      {"median log10 ||CoV||, planned", {median_log_cov}, nan, nan},
                      {"fit residual of each view's samples (RMS / mean)", {residual}, nan, nan}});
  });
  const nlohmann::json report = {{"atlas", R},
                                 {"texels", object.atlas.texels.size()},
                                 {"fitted_texels", f.fitted_alone()},
                                 {"fitted_through_clusters", f.fitted() - f.fitted_alone()},
                                 {"channels", C},
                                 {"samples", samples.samples.size()},
                                 {"views", per_view},
                                 {"clusters", clusters},
                                 {"splits", f.splits},
                                 {"merges", f.merges},
                                 {"dropped", f.dropped},
                                 {"rank_fraction", rank_fraction},
                                 {"rms_normalised_residual", f.rms}};
  files.add(dir / "report.json", [&](const fs::path& p) { base::write_json_file(p.string(), report); });
  files.commit();
}

}  // namespace gonio::fit
