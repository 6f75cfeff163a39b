// The objective on the CPU: per-position visibility cached, per-point gains from the cached
// eigen-decompositions, texels in fixed chunks whose partial sums are added in order, so the
// result does not depend on the number of threads.

#include <Eigen/Geometry>
#include <algorithm>
#include <bit>
#include <cmath>
#include <mutex>
#include <stdexcept>
#include <unordered_map>

#include "gonio/planner/evaluator.h"
#include "gonio/planner/samples.h"
#include "gonio/planner/symmetric_eigen.h"
#include "gonio/planner/thread_pool.h"

namespace gonio::planner {

double separation(const View& view) {
  const double c = view.camera.normalized().dot(view.light.normalized());
  return std::acos(std::clamp(c, -1.0, 1.0));
}

std::string EvaluatorOptions::validate() const {
  if (auto why = uncertainty.validate(); !why.empty()) return why;
  if (!(camera_fov >= 0.0 && camera_fov < std::numbers::pi))
    return "the camera's field of view must lie in (0, 180) degrees";
  if (!(min_separation >= 0.0 && min_separation < std::numbers::pi))
    return "the minimum separation must lie in [0, 180) degrees";
  return {};
}

void PlanningSurface::set_uniform_beta(std::span<const double> b) {
  beta.resize(texels.size() * b.size());
  for (std::size_t i = 0; i < texels.size(); ++i) std::copy(b.begin(), b.end(), beta.begin() + i * b.size());
}

double Evaluator::evaluate(const View& view) {
  double g = 0.0;
  evaluate(std::span<const View>(&view, 1), std::span<double>(&g, 1));
  return g;
}

namespace {

constexpr std::size_t kChunkWords = 32;  // 2048 texels per chunk
// Texels a batch of views goes through together: their state (~330 bytes a texel) stays in
// a core's L2 cache from one view to the next.
constexpr std::size_t kTileWords = 4;
// Views evaluated together, and the positions among them: each position keeps 6 kB of
// directions per tile (128: 0.8 MB a thread), each view a partial sum per chunk.
constexpr std::size_t kGroupPositions = 128;
constexpr std::size_t kGroupViews = 4096;
constexpr std::size_t kCacheCapacity = 1024;

// What one position reaches: lit = unoccluded and within the angle limit; seen = lit and
// inside the camera's image, for when the position holds the camera.
struct Reach {
  geometry::TexelBits lit, seen;
};

// One position's directions to the texels of a tile [t0, t1) (words) that it reaches, in their
// local frames, and which of them it faces within the angle limit.
struct PositionTile {
  std::uint64_t faces[kTileWords];
  double dir[kTileWords * 64][3];

  void fill(const PlanningSurface& s, const Eigen::Vector3d& p, const geometry::TexelBits& lit, double cos_max,
            std::size_t t0, std::size_t t1) {
    for (std::size_t w = t0; w < t1; ++w) {
      std::uint64_t bits = lit[w], facing = 0;
      while (bits) {
        const int b = std::countr_zero(bits);
        bits &= bits - 1;
        const std::size_t j = (w - t0) * 64 + static_cast<std::size_t>(b);
        if (local_direction(s.texels[w * 64 + static_cast<std::size_t>(b)], p.x(), p.y(), p.z(), dir[j]) > cos_max)
          facing |= std::uint64_t{1} << b;
      }
      faces[w - t0] = facing;
    }
  }
};

}  // namespace

void check_parameters(const BrdfModel& model, std::size_t points, std::span<const double> beta) {
  const std::size_t L = static_cast<std::size_t>(model.parameter_count());
  if (beta.size() != points * L)
    throw std::invalid_argument("the surface needs " + std::to_string(points) + " parameter vectors of " +
                                std::to_string(L) + ", got " + std::to_string(beta.size()) + " values");
  for (std::size_t i = 0; i < points; ++i)
    if (auto why = model.check(beta.subspan(i * L, L)); !why.empty())
      throw std::invalid_argument("point " + std::to_string(i) + ": " + why);
}

namespace {

class CpuEvaluator final : public Evaluator {
 public:
  CpuEvaluator(PlanningSurface surface, const EvaluatorOptions& options)
      : s_(std::move(surface)),
        o_(options),
        L_(s_.model->parameter_count()),
        field_(s_.texels.size(), L_, options.uncertainty),
        pool_(options.threads),
        cos_max_(std::cos(options.uncertainty.max_angle)),
        words_(geometry::texel_words(s_.texels.size())),
        chunks_((words_ + kChunkWords - 1) / kChunkWords),
        total_H_(static_cast<std::size_t>(L_) * L_, 0.0),
        lafortune_(dynamic_cast<const LafortuneModel*>(s_.model.get()) != nullptr) {
    if (auto why = o_.validate(); !why.empty()) throw std::invalid_argument(why);
    if (s_.beta.size() != s_.texels.size() * L_)
      throw std::invalid_argument("the surface needs one parameter vector per texel");
  }

  std::string name() const override { return "cpu"; }
  const UncertaintyField& field() const override { return field_; }
  std::size_t evaluations() const override { return evaluations_; }

  void evaluate(std::span<const View> views, std::span<double> gains) override {
    if (views.size() != gains.size()) throw std::invalid_argument("one gain per view");
    std::vector<const Reach*> cams(views.size()), lights(views.size());
    prepare(views, cams, lights);
    evaluate_with(views, cams, lights, gains);
  }

  void rebase(std::span<const double> beta, std::span<const View> committed) override {
    check_parameters(*s_.model, s_.texels.size(), beta);
    s_.beta.assign(beta.begin(), beta.end());
    field_ = UncertaintyField(s_.texels.size(), L_, o_.uncertainty);
    std::fill(total_H_.begin(), total_H_.end(), 0.0);
    for (const View& v : committed) commit(v);
  }

  void commit(const View& view) override {
    std::vector<const Reach*> cam(1), light(1);
    prepare(std::span<const View>(&view, 1), cam, light);
    const Reach& c = *cam[0];
    const Reach& l = *light[0];
    if (o_.objective == Objective::homogeneous) {
      std::vector<Accumulator> accs(chunks_, Accumulator(L_));
      pool_.for_each(chunks_, [&](std::size_t k) { accumulate(view, c, l, k, accs[k]); });
      for (const auto& a : accs)
        for (int i = 0; i < L_ * L_; ++i) total_H_[i] += a.H[i];
    }
    pool_.for_each(chunks_, [&](std::size_t k) {
      for_each_sample(view, c, l, k, [&](std::size_t i, const double* g, double w) { field_.add_sample(i, g, w); });
    });
  }

 private:
  void evaluate_with(std::span<const View> views, std::span<const Reach* const> cams,
                     std::span<const Reach* const> lights, std::span<double> gains) {
    evaluations_ += views.size();
    if (o_.objective == Objective::homogeneous) {
      // Each view's chunks added in order: over the views where there are enough of them, over
      // the chunks otherwise.
      if (views.size() >= 2 * static_cast<std::size_t>(pool_.size())) {
        pool_.for_each(views.size(), [&](std::size_t k) {
          gains[k] = 0.0;
          if (!separated(views[k])) return;
          Accumulator acc(L_), part(L_);
          for (std::size_t c = 0; c < chunks_; ++c) {
            part.clear();
            accumulate(views[k], *cams[k], *lights[k], c, part);
            acc.add(part);
          }
          gains[k] = homogeneous_gain(acc);
        });
        return;
      }
      std::vector<Accumulator> accs(chunks_, Accumulator(L_));
      for (std::size_t k = 0; k < views.size(); ++k) {
        if (!separated(views[k])) {
          gains[k] = 0.0;
          continue;
        }
        pool_.for_each(chunks_, [&](std::size_t c) {
          accs[c].clear();
          accumulate(views[k], *cams[k], *lights[k], c, accs[c]);
        });
        Accumulator acc(L_);
        for (const auto& a : accs) acc.add(a);
        gains[k] = homogeneous_gain(acc);
      }
      return;
    }
    // In groups of views over few positions, which bounds what a thread keeps of their directions.
    Group g;
    std::unordered_map<const Reach*, std::size_t> index;  // of g's positions
    std::size_t k0 = 0;
    for (std::size_t k = 0; k <= views.size(); ++k) {
      const bool fits = k < views.size() && k - k0 < kGroupViews &&
                        index.size() + !index.count(cams[k]) + !index.count(lights[k]) <= kGroupPositions;
      if (!fits && k > k0) {
        const std::size_t n = k - k0;
        gains_of_group(g, views.subspan(k0, n), cams.subspan(k0, n), lights.subspan(k0, n), gains.subspan(k0, n));
        g = {};
        index.clear();
        k0 = k;
      }
      if (k == views.size()) break;
      auto position = [&](const Reach* r, const Eigen::Vector3d& p) {
        auto [it, fresh] = index.try_emplace(r, g.reaches.size());
        if (fresh) {
          g.reaches.push_back(r);
          g.positions.push_back(p);
        }
        return it->second;
      };
      g.cam_of.push_back(position(cams[k], views[k].camera));
      g.light_of.push_back(position(lights[k], views[k].light));
    }
  }

  // A group's distinct positions (with what each reaches), and each view's two among them.
  struct Group {
    std::vector<const Reach*> reaches;
    std::vector<Eigen::Vector3d> positions;
    std::vector<std::size_t> cam_of, light_of;
  };

  // Tile by tile, every view: a tile's texels are read from memory once for the whole group,
  // and each position's directions to them computed once for all the views that use it.
  // Each view's gain over a chunk still adds its texels in order, and the chunks' sums are
  // added in order, so the result depends neither on the batch nor on the threads.
  void gains_of_group(const Group& g, std::span<const View> views, std::span<const Reach* const> cams,
                      std::span<const Reach* const> lights, std::span<double> gains) {
    const std::size_t K = views.size();
    const auto& reaches = g.reaches;
    const auto& positions = g.positions;
    const auto &cam_of = g.cam_of, &light_of = g.light_of;
    std::vector<char> active(K);
    for (std::size_t k = 0; k < K; ++k) active[k] = separated(views[k]);
    std::vector<double> partial(chunks_ * K, 0.0);
    // A task is a chunk and a block of the views; blocks only where there are fewer chunks than
    // threads to keep busy (a small surface).
    const std::size_t threads = static_cast<std::size_t>(pool_.size());
    const std::size_t blocks = chunks_ >= 2 * threads ? 1 : std::min(K, (2 * threads + chunks_ - 1) / chunks_);
    pool_.for_each(chunks_ * blocks, [&](std::size_t task) {
      thread_local std::vector<PositionTile> tiles;  // at most kGroupPositions, kept per thread
      if (tiles.size() < reaches.size()) tiles.resize(reaches.size());
      const std::size_t c = task / blocks, b = task % blocks;
      const std::size_t k0 = K * b / blocks, k1 = K * (b + 1) / blocks;
      std::vector<char> used(reaches.size(), 0);
      for (std::size_t k = k0; k < k1; ++k)
        if (active[k]) used[cam_of[k]] = used[light_of[k]] = 1;
      double* sums = &partial[c * K];
      const std::size_t w0 = c * kChunkWords, w1 = std::min(words_, w0 + kChunkWords);
      for (std::size_t t0 = w0; t0 < w1; t0 += kTileWords) {
        const std::size_t t1 = std::min(w1, t0 + kTileWords);
        for (std::size_t p = 0; p < reaches.size(); ++p)
          if (used[p]) tiles[p].fill(s_, positions[p], reaches[p]->lit, cos_max_, t0, t1);
        for (std::size_t k = k0; k < k1; ++k)
          if (active[k])
            sums[k] = tile_gain(sums[k], tiles[cam_of[k]], tiles[light_of[k]], cams[k]->seen, lights[k]->lit, t0, t1);
      }
    });
    for (std::size_t k = 0; k < K; ++k) {
      double total = 0.0;
      for (std::size_t c = 0; c < chunks_; ++c) total += partial[c * K + k];
      gains[k] = active[k] ? total : 0.0;
    }
  }

  // Sum of w g g^T, for the homogeneous objective.
  struct Accumulator {
    explicit Accumulator(int L) : H(static_cast<std::size_t>(L) * L, 0.0) {}
    std::vector<double> H;
    void clear() { std::fill(H.begin(), H.end(), 0.0); }
    void add(const Accumulator& o) {
      for (std::size_t i = 0; i < H.size(); ++i) H[i] += o.H[i];
    }
  };

  // Calls fn(texel, g, w) for every texel of chunk c that the view sees and lights.
  template <typename Fn>
  void for_each_sample(const View& view, const Reach& cam, const Reach& light, std::size_t c, Fn&& fn) const {
    const std::size_t w0 = c * kChunkWords, w1 = std::min(words_, w0 + kChunkWords);
    planner::for_each_sample(s_, view, cam.seen, light.lit, cos_max_, w0, w1, fn,
                             [&](std::size_t i) { field_.prefetch(i); });
  }

  // Camera and light far enough apart for the view to gain anything (section 6.2).
  bool separated(const View& view) const { return separation(view) >= o_.min_separation; }

  // gain plus the gains of the tile's samples, in texel order, given the positions' tiles; what
  // for_each_sample and field_.gain give, in the same order of operations.
  double tile_gain(double gain, const PositionTile& cam, const PositionTile& light, const geometry::TexelBits& seen,
                   const geometry::TexelBits& lit, std::size_t t0, std::size_t t1) const {
    std::size_t index[64];
    const double *li[64], *lo[64];
    double g[64 * 16];
    for (std::size_t w = t0; w < t1; ++w) {
      std::uint64_t bits = seen[w] & lit[w] & cam.faces[w - t0] & light.faces[w - t0];
      int n = 0;
      while (bits) {
        const int b = std::countr_zero(bits);
        bits &= bits - 1;
        const std::size_t j = (w - t0) * 64 + static_cast<std::size_t>(b);
        index[n] = w * 64 + static_cast<std::size_t>(b);
        lo[n] = cam.dir[j];
        li[n] = light.dir[j];
        __builtin_prefetch(&s_.beta[index[n] * L_]);
        field_.prefetch(index[n]);
        ++n;
      }
      for (int j = 0; j < n; ++j) sample_gradient(s_, lafortune_, L_, index[j], li[j], lo[j], &g[j * L_]);
      for (int j = 0; j < n; ++j) gain += field_.gain(index[j], &g[j * L_], li[j][2] * lo[j][2]);
    }
    return gain;
  }

  // Adds the chunk's w g g^T to acc (the homogeneous objective).
  void accumulate(const View& view, const Reach& cam, const Reach& light, std::size_t c, Accumulator& acc) const {
    const double rho = o_.uncertainty.factor_two ? 2.0 : 1.0;
    for_each_sample(view, cam, light, c, [&](std::size_t, const double* g, double w) {
      for (int r = 0; r < L_; ++r)
        for (int q = 0; q < L_; ++q) acc.H[r * L_ + q] += rho * w * g[r] * g[q];
    });
  }

  // U(sum H) - U(sum H + the view's), the homogeneous objective.
  double homogeneous_gain(const Accumulator& view) const {
    std::vector<double> after(total_H_);
    for (std::size_t i = 0; i < after.size(); ++i) after[i] += view.H[i];
    return rank_continued_uncertainty_of(total_H_.data(), L_, o_.uncertainty) -
           rank_continued_uncertainty_of(after.data(), L_, o_.uncertainty);
  }

  // Looks up (computing where missing, in parallel) what each view's positions reach.
  void prepare(std::span<const View> views, std::vector<const Reach*>& cams, std::vector<const Reach*>& lights) {
    std::vector<geometry::PositionKey> missing;
    auto key = [](const Eigen::Vector3d& p) { return geometry::PositionKey(p); };
    {
      std::lock_guard lock(cache_mutex_);
      // Only the positions not yet cached count against the capacity (a batch of many pairs
      // of few positions keeps what it reuses); past it, the cache restarts with this batch's.
      auto find_missing = [&] {
        missing.clear();
        for (const View& v : views)
          for (const auto* p : {&v.camera, &v.light}) {
            const geometry::PositionKey k = key(*p);
            if (!cache_.count(k)) {
              cache_.emplace(k, nullptr);
              missing.push_back(k);
            }
          }
      };
      const std::size_t before = cache_.size();
      find_missing();
      if (before + missing.size() > kCacheCapacity) {
        cache_.clear();
        find_missing();
      }
    }
    std::vector<std::unique_ptr<Reach>> computed(missing.size());
    pool_.for_each(missing.size(), [&](std::size_t m) {
      const Eigen::Vector3d p(missing[m].x, missing[m].y, missing[m].z);
      auto r = std::make_unique<Reach>();
      s_.visibility->reachable_from(p, cos_max_, r->lit);
      const double fov = o_.camera_fov;
      // A camera that frames the bounding sphere sees all it does not occlude.
      const double framing = 2.0 * std::asin(std::min(1.0, 1.0 / p.norm()));
      if (fov > 0.0 && fov < framing) {
        geometry::inside_field_of_view(s_.texels, p, fov, r->seen);
        for (std::size_t w = 0; w < r->seen.size(); ++w) r->seen[w] &= r->lit[w];
      } else {
        r->seen = r->lit;
      }
      computed[m] = std::move(r);
    });
    std::lock_guard lock(cache_mutex_);
    for (std::size_t m = 0; m < missing.size(); ++m) cache_[missing[m]] = std::move(computed[m]);
    for (std::size_t k = 0; k < views.size(); ++k) {
      cams[k] = cache_.at(key(views[k].camera)).get();
      lights[k] = cache_.at(key(views[k].light)).get();
    }
  }

  PlanningSurface s_;
  EvaluatorOptions o_;
  int L_;
  UncertaintyField field_;
  ThreadPool pool_;
  double cos_max_;
  std::size_t words_, chunks_;
  std::vector<double> total_H_;
  bool lafortune_;
  std::size_t evaluations_ = 0;
  std::mutex cache_mutex_;
  std::unordered_map<geometry::PositionKey, std::unique_ptr<Reach>, geometry::PositionKeyHash> cache_;
};

}  // namespace

std::unique_ptr<Evaluator> make_cpu_evaluator(PlanningSurface surface, const EvaluatorOptions& options) {
  if (!surface.model || !surface.visibility) throw std::invalid_argument("incomplete planning surface");
  return std::make_unique<CpuEvaluator>(std::move(surface), options);
}

}  // namespace gonio::planner
