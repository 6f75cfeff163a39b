#include "gonio/fit/resample.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <stdexcept>

namespace gonio::fit {

std::string RadianceImage::validate() const {
  if (width < 1 || height < 1) return "the radiance image is empty";
  if (channels != 1 && channels != 3) return "a radiance image has 1 or 3 channels, not " + std::to_string(channels);
  const std::size_t n = static_cast<std::size_t>(width) * height;
  if (values.size() != n * channels)
    return "the radiance image holds " + std::to_string(values.size()) + " values, not " + std::to_string(n * channels);
  if (valid.size() != n) return "the radiance image's validity mask does not match its size";
  return {};
}

std::string ResampleOptions::validate() const {
  if (!(max_angle > 0 && max_angle < std::numbers::pi / 2)) return "max_angle must lie in (0, 90) degrees";
  if (edge_margin < 0 || edge_margin > 16) return "edge_margin must lie in [0, 16] pixels";
  if (!(noise_floor >= 0) || !std::isfinite(noise_floor)) return "noise_floor must be a finite number >= 0";
  if (!(lookup_tolerance >= 0) || !std::isfinite(lookup_tolerance))
    return "lookup_tolerance must be a finite number >= 0";
  return {};
}

namespace {

// Catmull-Rom weights of the four pixel centres around a point at fraction t past the second.
// Exact for quadratics, where bilinear weights are exact only for lines: a highlight a few
// pixels wide keeps its peak instead of being cut towards its neighbours.
void cubic_weights(double t, double w[4]) {
  const double t2 = t * t, t3 = t2 * t;
  w[0] = 0.5 * (-t3 + 2 * t2 - t);
  w[1] = 0.5 * (3 * t3 - 5 * t2 + 2);
  w[2] = 0.5 * (-3 * t3 + 4 * t2 + t);
  w[3] = 0.5 * (t3 - t2);
}

// A cubic's value between the middle two of four samples, kept where the samples allow it: never
// below the lesser of the two, and above the greater only where they stand higher than the outer
// two (a peak between them). Where the samples run one way (a highlight's flank, a material's
// border) the value lies between its two neighbours, so a step two pixels off cannot reach in.
double shaped(double cubic, const double v[4]) {
  const double lo = std::min(v[1], v[2]), hi = std::max(v[1], v[2]);
  const bool peak = v[1] > v[0] && v[2] > v[3];
  return std::max(lo, peak ? cubic : std::min(cubic, hi));
}

}  // namespace

std::vector<Sample> resample_view(const std::vector<geometry::Texel>& texels, const geometry::Visibility& visibility,
                                  const ViewGeometry& view, const RadianceImage& image, const ResampleOptions& options,
                                  ResampleStats* stats) {
  if (auto why = image.validate(); !why.empty()) throw std::invalid_argument(why);
  if (auto why = options.validate(); !why.empty()) throw std::invalid_argument(why);
  if (auto why = view.camera.validate(); !why.empty()) throw std::invalid_argument("the view's camera: " + why);
  if (view.camera.width != image.width || view.camera.height != image.height)
    throw std::invalid_argument("the camera model is " + std::to_string(view.camera.width) + "x" +
                                std::to_string(view.camera.height) + ", the frame " + std::to_string(image.width) +
                                "x" + std::to_string(image.height));
  if (!(view.intensity > 0) || !std::isfinite(view.intensity))
    throw std::invalid_argument("the light's intensity must be > 0 W/sr");
  if (!(view.metres_per_unit > 0) || !std::isfinite(view.metres_per_unit))
    throw std::invalid_argument("the object's radius must be > 0 m");
  if (!(view.light.norm() > 1.0) || !view.light.allFinite())
    throw std::invalid_argument("the light must lie outside the object's bounding sphere");

  const double cos_max = std::cos(options.max_angle);
  const Eigen::Vector3d eye = view.camera.centre();
  geometry::TexelBits seen, lit;
  visibility.reachable_from(eye, cos_max, seen);
  visibility.reachable_from(view.light, cos_max, lit);

  ResampleStats s;
  std::vector<Sample> out;
  // The lookup's own pixels must be measurements too: the cubic one reaches one pixel further.
  const int W = image.width, H = image.height, C = image.channels;
  const int m = std::max(options.edge_margin, options.cubic ? 1 : 0);
  auto valid_at = [&](int x, int y) { return image.valid[static_cast<std::size_t>(y) * W + x] != 0; };
  for (std::size_t w = 0; w < seen.size(); ++w) {
    std::uint64_t bits = seen[w] & lit[w];
    while (bits) {
      const std::size_t i = w * 64 + static_cast<std::size_t>(std::countr_zero(bits));
      bits &= bits - 1;
      const geometry::Texel& t = texels[i];
      const Eigen::Vector3d wo = (eye - t.position).normalized();
      const Eigen::Vector3d to_light = view.light - t.position;
      const Eigen::Vector3d wi = to_light.normalized();
      const double co = wo.dot(t.normal), ci = wi.dot(t.normal);
      if (!(co > cos_max && ci > cos_max)) continue;
      ++s.seen_and_lit;
      Eigen::Vector2d px;
      if (!view.camera.project(t.position, px)) {
        ++s.outside;
        continue;
      }
      const double fx = px.x() - 0.5, fy = px.y() - 0.5;
      if (!(fx > -1 && fy > -1 && fx < W && fy < H)) {  // also before the cast: far off, a point's int overflows
        ++s.outside;
        continue;
      }
      const int x0 = static_cast<int>(std::floor(fx)), y0 = static_cast<int>(std::floor(fy));
      if (x0 - m < 0 || y0 - m < 0 || x0 + 1 + m >= W || y0 + 1 + m >= H) {
        ++s.outside;
        continue;
      }
      bool ok = true;
      for (int y = y0 - m; y <= y0 + 1 + m && ok; ++y)
        for (int x = x0 - m; x <= x0 + 1 + m && ok; ++x) ok = valid_at(x, y);
      if (!ok) {
        ++s.invalid;
        continue;
      }
      const double ax = fx - x0, ay = fy - y0;
      // Between the pixel centres around the point: 4 x 4 of them (cubic) or 2 x 2 (bilinear).
      double wx[4] = {0, 1 - ax, ax, 0}, wy[4] = {0, 1 - ay, ay, 0};
      if (options.cubic) {
        cubic_weights(ax, wx);
        cubic_weights(ay, wy);
      }
      const double r2 = to_light.squaredNorm() * view.metres_per_unit * view.metres_per_unit;
      const double irradiance = view.intensity * ci / r2;  // W m^-2 at the point
      Sample smp;
      smp.texel = static_cast<std::uint32_t>(i);
      bool dark = false;
      double spread = 0;  // the cubic's and the bilinear lookup's difference, relative
      for (int c = 0; c < C; ++c) {
        auto v = [&](int x, int y) {
          return static_cast<double>(image.values[(static_cast<std::size_t>(y) * W + x) * C + c]);
        };
        double L = 0;
        if (options.cubic) {
          // Along each of the four rows, then down the four results, each pass kept in shape.
          double rows[4];
          for (int j = 0; j < 4; ++j) {
            const double row[4] = {v(x0 - 1, y0 - 1 + j), v(x0, y0 - 1 + j), v(x0 + 1, y0 - 1 + j),
                                   v(x0 + 2, y0 - 1 + j)};
            rows[j] = shaped(wx[0] * row[0] + wx[1] * row[1] + wx[2] * row[2] + wx[3] * row[3], row);
          }
          L = shaped(wy[0] * rows[0] + wy[1] * rows[1] + wy[2] * rows[2] + wy[3] * rows[3], rows);
        } else {
          for (int j = 1; j < 3; ++j)
            for (int k = 1; k < 3; ++k) L += wy[j] * wx[k] * v(x0 - 1 + k, y0 - 1 + j);
        }
        if (options.cubic) {
          const double bilinear = (1 - ay) * ((1 - ax) * v(x0, y0) + ax * v(x0 + 1, y0)) +
                                  ay * ((1 - ax) * v(x0, y0 + 1) + ax * v(x0 + 1, y0 + 1));
          spread = std::max(spread, std::abs(L - bilinear) / std::max(L, 1e-300));
        }
        dark = dark || !(L > options.noise_floor);
        smp.value[c] = static_cast<float>(L / irradiance);
      }
      if (dark) {
        ++s.dark;
        continue;
      }
      const Eigen::Vector3d li(wi.dot(t.tangent), wi.dot(t.bitangent), ci),
          lo(wo.dot(t.tangent), wo.dot(t.bitangent), co);
      for (int k = 0; k < 3; ++k) {
        smp.wi[k] = static_cast<float>(li[k]);
        smp.wo[k] = static_cast<float>(lo[k]);
      }
      const double trust =
          options.lookup_tolerance > 0 ? 1.0 / (1.0 + std::pow(spread / options.lookup_tolerance, 2)) : 1.0;
      smp.weight = static_cast<float>(ci * co * trust);
      out.push_back(smp);
    }
  }
  s.samples = out.size();
  if (stats) *stats = s;
  return out;
}

}  // namespace gonio::fit
