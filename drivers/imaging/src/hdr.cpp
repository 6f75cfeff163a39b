#include "gonio/imaging/hdr.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace gonio::drivers {

namespace {
int full_scale(const Frame& f) {
  const int format_max = bits_per_value(f.format) == 8 ? 255 : 65535;
  return f.max_value > 0 ? std::min(f.max_value, format_max) : format_max;
}
}  // namespace

std::string HdrOptions::validate() const {
  if (!(saturation > 0 && saturation <= 1)) return "saturation must lie in (0, 1]";
  if (!(floor >= 0)) return "the floor must be >= 0 counts";
  if (!(hot > 0 && hot <= 1)) return "the hot-pixel level must lie in (0, 1]";
  if (!(well_exposed > 0 && well_exposed < saturation)) return "well_exposed must lie in (0, saturation)";
  if (response.size() % 256 != 0) return "a response curve has 256 values per channel";
  for (std::size_t i = 0; i < response.size(); ++i)
    if (!std::isfinite(response[i])) return "the response curve holds a value that is not finite";
  return {};
}

HdrImage merge_bracket(std::span<const Frame> bracket, std::span<const Frame> darks, const HdrOptions& o) {
  if (auto why = o.validate(); !why.empty()) throw CameraError("HDR: " + why);
  if (bracket.empty()) throw CameraError("HDR: the bracket is empty");
  const Frame& first = bracket.front();
  auto same = [&](const Frame& f) {
    return f.width == first.width && f.height == first.height && f.format == first.format &&
           f.pixels.size() == static_cast<std::size_t>(first.width) * first.height * channels(first.format);
  };
  for (const auto& f : bracket) {
    if (!same(f)) throw CameraError("HDR: the bracket's frames differ in size or format");
    if (!(f.exposure > 0)) throw CameraError("HDR: every frame needs a positive exposure");
  }
  for (const auto& d : darks)
    if (!same(d)) throw CameraError("HDR: a dark frame does not match the bracket");

  const int ch = channels(first.format);
  if (!o.response.empty() && (bits_per_value(first.format) != 8 || o.response.size() != 256u * ch))
    throw CameraError("HDR: a response curve is for 8-bit frames, 256 values per channel (" + std::to_string(256 * ch) +
                      " for " + to_string(first.format) + ")");
  // The linear value of a raw value of channel c.
  auto linear = [&](std::uint16_t raw, int c) {
    return o.response.empty() ? double(raw) : double(o.response[raw * ch + c]);
  };
  const std::size_t n = first.pixels.size();
  const double clip = o.saturation * full_scale(first);
  const double hot = o.hot * full_scale(first);
  HdrImage out;
  out.width = first.width;
  out.height = first.height;
  out.format = first.format;
  out.radiance.assign(n, 0.0f);
  out.flags.assign(n, 0);

  std::vector<const Frame*> dark_of(bracket.size(), nullptr);
  for (std::size_t k = 0; k < bracket.size(); ++k)
    for (const auto& d : darks)
      if (!dark_of[k] ||
          std::abs(d.exposure - bracket[k].exposure) < std::abs(dark_of[k]->exposure - bracket[k].exposure))
        dark_of[k] = &d;

  for (std::size_t i = 0; i < n; ++i) {
    bool is_hot = false;
    for (const auto& d : darks) is_hot = is_hot || d.pixels[i] >= hot;
    if (is_hot) {
      out.flags[i] = kHdrHot;
      continue;
    }
    // Inverse-variance weights under shot noise: the weight of value/exposure is the exposure.
    double sum = 0.0, weight = 0.0;
    bool all_clipped = true;
    for (std::size_t k = 0; k < bracket.size(); ++k) {
      const double raw = bracket[k].pixels[i], dark = dark_of[k] ? dark_of[k]->pixels[i] : 0.0;
      const bool clipped = raw >= clip, under = raw - dark < o.floor;
      const int c = static_cast<int>(i % ch);
      const double v = linear(bracket[k].pixels[i], c) - (dark_of[k] ? linear(dark_of[k]->pixels[i], c) : 0.0);
      all_clipped = all_clipped && clipped;
      if (clipped || under) continue;
      sum += v;  // = exposure * (v / exposure)
      weight += bracket[k].exposure;
    }
    if (weight > 0) {
      out.radiance[i] = static_cast<float>(sum / weight);
      out.flags[i] = kHdrValid;
    } else {
      out.flags[i] = all_clipped ? kHdrSaturated : kHdrUnderExposed;
    }
  }
  return out;
}

std::vector<double> choose_exposures(double darkest, double brightest, int full, const HdrOptions& o, int max_count,
                                     double min_exposure, double max_exposure) {
  if (auto why = o.validate(); !why.empty()) throw CameraError("HDR: " + why);
  if (!(darkest > 0 && brightest >= darkest && std::isfinite(brightest)))
    throw CameraError("HDR: the radiance range must satisfy 0 < darkest <= brightest");
  if (!(min_exposure > 0 && max_exposure >= min_exposure)) throw CameraError("HDR: bad exposure limits");
  const double sat = o.saturation * full, good = o.well_exposed * sat;
  // Longest: the darkest radiance well exposed; shortest: the brightest just under saturation.
  const double longest = std::clamp(good / darkest, min_exposure, max_exposure);
  const double shortest = std::clamp(0.9 * sat / brightest, min_exposure, longest);
  // Each frame covers radiances from well exposed to saturated: a factor sat / good.
  const double step = 0.9 * sat / good;
  const int count = 1 + static_cast<int>(std::ceil(std::log(longest / shortest) / std::log(step) - 1e-9));
  if (count > max_count) {
    std::ostringstream s;
    s << "HDR: radiances from " << darkest << " to " << brightest << " counts/s need " << count
      << " exposures, more than the " << max_count << " allowed";
    throw CameraError(s.str());
  }
  std::vector<double> e;
  for (int k = 0; k < count; ++k)
    e.push_back(count == 1 ? longest : shortest * std::pow(longest / shortest, double(k) / (count - 1)));
  return e;
}

}  // namespace gonio::drivers
