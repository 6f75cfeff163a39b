#include "gonio/fit/placement.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <stdexcept>

#include "gonio/geometry/optimise.h"

namespace gonio::fit {

namespace {

// Sets every pixel whose centre lies inside the triangle a, b, c (either winding).
void fill_triangle(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c, int width, int height,
                   std::vector<std::uint8_t>& mask) {
  if (!a.allFinite() || !b.allFinite() || !c.allFinite()) return;
  const double area = (b - a).x() * (c - a).y() - (b - a).y() * (c - a).x();
  if (area == 0.0) return;
  const double s = area > 0 ? 1.0 : -1.0;
  // The pixel range, clamped before the cast (a vertex just in front of the camera projects
  // arbitrarily far out).
  auto first = [](double lo, int n) { return static_cast<int>(std::clamp(std::floor(lo - 0.5), 0.0, double(n))); };
  auto last = [](double hi, int n) { return static_cast<int>(std::clamp(std::ceil(hi - 0.5), -1.0, double(n - 1))); };
  const int x0 = first(std::min({a.x(), b.x(), c.x()}), width), x1 = last(std::max({a.x(), b.x(), c.x()}), width);
  const int y0 = first(std::min({a.y(), b.y(), c.y()}), height), y1 = last(std::max({a.y(), b.y(), c.y()}), height);
  auto edge = [s](const Eigen::Vector2d& p, const Eigen::Vector2d& q, double x, double y) {
    return s * ((q.x() - p.x()) * (y - p.y()) - (q.y() - p.y()) * (x - p.x()));
  };
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      const double px = x + 0.5, py = y + 0.5;
      if (edge(a, b, px, py) >= 0 && edge(b, c, px, py) >= 0 && edge(c, a, px, py) >= 0)
        mask[static_cast<std::size_t>(y) * width + x] = 1;
    }
}

// Pixels where two masks disagree.
std::size_t disagreeing(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b) {
  std::size_t n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) n += a[i] != b[i];
  return n;
}

}  // namespace

std::string PlacementOptions::validate() const {
  if (!offset.allFinite()) return "the first guess of the offset must be finite";
  if (!std::isfinite(turn)) return "the first guess of the turn must be finite";
  if (turn_steps < 1 || turn_steps > 3600) return "turn_steps must lie in [1, 3600]";
  if (!(symmetric_spread >= 0.0)) return "symmetric_spread must be 0 or more";
  return {};
}

std::vector<std::uint8_t> silhouette_of(const geometry::Mesh& mesh, const Eigen::Vector3d& offset,
                                        const geometry::PinholeCamera& camera) {
  std::vector<std::uint8_t> mask(static_cast<std::size_t>(camera.width) * camera.height, 0);
  std::vector<Eigen::Vector2d> pixel(mesh.positions.size());
  std::vector<std::uint8_t> in_front(mesh.positions.size());
  for (std::size_t i = 0; i < mesh.positions.size(); ++i)
    in_front[i] = camera.project(mesh.positions[i] + offset, pixel[i]);
  for (const auto& t : mesh.triangles)
    if (in_front[t[0]] && in_front[t[1]] && in_front[t[2]])
      fill_triangle(pixel[t[0]], pixel[t[1]], pixel[t[2]], camera.width, camera.height, mask);
  return mask;
}

Placement estimate_placement(const MeshAtTurn& mesh_at_turn, std::span<const SilhouetteView> views,
                             const PlacementOptions& o) {
  if (auto why = o.validate(); !why.empty()) throw std::invalid_argument(why);
  if (views.empty()) throw std::invalid_argument("no silhouettes to place the object by");
  const geometry::Mesh first = mesh_at_turn(o.turn);
  double extent = 0.0;
  for (const auto& p : first.positions) extent = std::max(extent, p.norm());
  if (!(extent > 0.0)) throw std::invalid_argument("the mesh has no extent");
  std::size_t object_pixels = 0;
  for (std::size_t k = 0; k < views.size(); ++k) {
    const auto& v = views[k];
    geometry::PinholeCamera in_radii = v.camera;  // the camera's checks are in units of the object's size
    in_radii.translation /= extent;
    if (auto why = in_radii.validate(); !why.empty())
      throw std::invalid_argument("view " + std::to_string(k) + ": " + why);
    if (v.mask.size() != static_cast<std::size_t>(v.camera.width) * v.camera.height)
      throw std::invalid_argument("view " + std::to_string(k) + ": its mask has " + std::to_string(v.mask.size()) +
                                  " pixels, its camera " + std::to_string(v.camera.width) + " x " +
                                  std::to_string(v.camera.height));
    if (std::any_of(v.mask.begin(), v.mask.end(), [](std::uint8_t m) { return m > 1; }))
      throw std::invalid_argument("view " + std::to_string(k) + ": a mask holds 0 (background) and 1 (object) only");
    const auto n = static_cast<std::size_t>(std::count(v.mask.begin(), v.mask.end(), 1));
    if (n == 0) throw std::invalid_argument("view " + std::to_string(k) + ": the object is nowhere in its silhouette");
    object_pixels += n;
  }

  int evaluations = 0;
  auto disagreement = [&](const Eigen::Vector3d& offset, const geometry::Mesh& mesh, std::vector<double>* per_view) {
    ++evaluations;
    std::size_t wrong = 0;
    for (const auto& v : views) {
      const std::size_t w = disagreeing(silhouette_of(mesh, offset, v.camera), v.mask);
      wrong += w;
      if (per_view)
        per_view->push_back(double(w) / double(std::max<std::size_t>(1, std::count(v.mask.begin(), v.mask.end(), 1))));
    }
    return double(wrong) / double(object_pixels);
  };

  // Every turn around the circle at the guessed offset: the refinement starts from the best, as
  // the disagreement has a minimum per symmetry of the shape.
  std::vector<double> by_turn(o.turn_steps);
  int best_step = 0;
  for (int s = 0; s < o.turn_steps; ++s) {
    by_turn[s] = disagreement(o.offset, mesh_at_turn(o.turn + 2.0 * std::numbers::pi * s / o.turn_steps), nullptr);
    if (by_turn[s] < by_turn[best_step]) best_step = s;
  }
  const auto [lo, hi] = std::minmax_element(by_turn.begin(), by_turn.end());
  Placement p;
  p.turn_determined = o.turn_steps > 1 && *hi - *lo > o.symmetric_spread * std::max(*lo, 1e-12);

  // The refinement's coordinates: the offset in tenths of the object's radius and the turn in
  // tenths of a radian, so one simplex step means a like change of silhouette in each.
  const double length = 0.1 * extent, angle = 0.1;
  const double turn0 = p.turn_determined ? o.turn + 2.0 * std::numbers::pi * best_step / o.turn_steps : o.turn;
  const int n = p.turn_determined ? 4 : 3;
  auto placement_of = [&](const Eigen::VectorXd& x) {
    return std::pair<Eigen::Vector3d, double>{o.offset + length * x.head<3>(), turn0 + (n == 4 ? angle * x[3] : 0.0)};
  };
  geometry::Mesh fixed_turn;
  if (n == 3) fixed_turn = mesh_at_turn(turn0);
  const geometry::Objective4 f = [&](const Eigen::VectorXd& x) {
    const auto [offset, turn] = placement_of(x);
    return n == 4 ? disagreement(offset, mesh_at_turn(turn), nullptr) : disagreement(offset, fixed_turn, nullptr);
  };
  // The disagreement is a count of pixels, flat between steps: restarts at shrinking steps
  // settle the simplex into the step nearest the minimum.
  std::mt19937_64 rng(o.seed);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
  for (double step : {1.0, 0.3, 0.1, 0.03}) x = geometry::minimise_nelder_mead(f, x, step, 150, rng).x;
  const auto [offset, turn] = placement_of(x);
  p.offset = offset;
  p.turn = std::remainder(turn, 2.0 * std::numbers::pi);
  p.disagreement = disagreement(offset, mesh_at_turn(turn), &p.per_view);
  p.evaluations = evaluations;
  return p;
}

std::vector<std::uint8_t> silhouette_mask(std::span<const float> radiance) {
  float top = 0.0f;
  for (float v : radiance)
    if (std::isfinite(v)) top = std::max(top, v);
  if (!(top > 0.0f)) throw std::invalid_argument("the image is dark: no object to tell from the background");
  // Log radiance over six decades below the brightest finite pixel; darker (noise at or below
  // zero, NaN) counts as the floor, +inf as the top.
  constexpr int kBins = 256;
  const double hi = std::log10(double(top)), lo = hi - 6.0;
  auto bin = [&](float v) {
    if (v == std::numeric_limits<float>::infinity()) return kBins - 1;
    const double l = (std::isfinite(v) && v > 0.0f) ? std::log10(double(v)) : lo;
    return std::clamp(static_cast<int>((l - lo) / (hi - lo) * kBins), 0, kBins - 1);
  };
  std::vector<double> histogram(kBins, 0.0);
  for (float v : radiance) histogram[bin(v)] += 1.0;
  // Otsu: the threshold that maximises the variance between the two classes.
  const double total = double(radiance.size());
  double sum = 0.0;
  for (int i = 0; i < kBins; ++i) sum += i * histogram[i];
  double below = 0.0, below_sum = 0.0, best = -1.0;
  int threshold = -1;
  for (int t = 0; t < kBins - 1; ++t) {
    below += histogram[t];
    below_sum += t * histogram[t];
    if (below == 0.0 || below == total) continue;
    const double m0 = below_sum / below, m1 = (sum - below_sum) / (total - below);
    const double between = below * (total - below) * (m0 - m1) * (m0 - m1);
    if (between > best) {
      best = between;
      threshold = t;
    }
  }
  if (threshold < 0) throw std::invalid_argument("the image has one level only: no object to tell from the background");
  std::vector<std::uint8_t> mask(radiance.size());
  for (std::size_t i = 0; i < radiance.size(); ++i) mask[i] = bin(radiance[i]) > threshold;
  return mask;
}

}  // namespace gonio::fit
