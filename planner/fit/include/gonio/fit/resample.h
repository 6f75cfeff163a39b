#pragma once
// A captured view folded into the atlas (Lensch et al. 2003, figure 2: visibility, shadows,
// resampling): for every texel the view sees and lights, the BRDF value the frame shows there,
// with the directions in the texel's local frame. What a refit reads instead of the frames.

#include <cstdint>
#include <numbers>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "gonio/geometry/atlas.h"
#include "gonio/geometry/pinhole_camera.h"
#include "gonio/geometry/visibility.h"

namespace gonio::fit {

// A view's HDR radiance in calibrated units (W m^-2 sr^-1), `channels` values per pixel
// interleaved, row 0 at the top; `valid` per pixel (0: saturated, under-exposed, hot — not a
// measurement).
struct RadianceImage {
  int width = 0, height = 0, channels = 1;
  std::vector<float> values;
  std::vector<std::uint8_t> valid;
  std::string validate() const;
};

// Where the camera and the light stood, in the object frame (bounding-sphere radii), and what
// turns radiance into a BRDF value.
struct ViewGeometry {
  geometry::PinholeCamera camera;  // its centre is the camera's position
  Eigen::Vector3d light = Eigen::Vector3d::Zero();
  double intensity = 1.0;        // the light's radiant intensity, W/sr
  double metres_per_unit = 1.0;  // the bounding sphere's radius, metres
};

struct ResampleOptions {
  double max_angle = 80.0 * std::numbers::pi / 180.0;  // beyond this from the normal: no sample
  // Pixels around the four nearest pixel centres that must all be valid measurements (a
  // silhouette, a shadow's or a highlight's clipped edge nearby makes the lookup mix two
  // things); the cubic lookup reads one pixel around them, so it checks at least that.
  int edge_margin = 1;
  // The radiance between pixel centres by Catmull-Rom (4 x 4 pixels) rather than bilinear (2 x 2):
  // a sharp highlight only a few pixels wide keeps its height. Slightly noisier on broad lobes.
  // Kept in shape, row by row and then down: never below the lesser of the two nearest pixels
  // (the cubic's undershoot beside a peak), and above the greater only at a peak, so a step a
  // pixel or two away (a material's border) does not reach in.
  bool cubic = true;
  // Where the radiance curves within a few pixels (a narrow highlight's peak, a material's
  // border) the lookup errs most: a sample whose cubic and bilinear lookups differ by this share
  // of its value counts half, by twice as much a fifth (weight / (1 + (difference / tolerance)^2)).
  // 0: every lookup counts in full. Cubic lookups only.
  double lookup_tolerance = 0.1;
  // Radiance below this (W m^-2 sr^-1, any channel) is noise, not a sample.
  double noise_floor = 0.0;
  std::string validate() const;
};

// One sample: 44 bytes, fixed layout (the sample file stores it as is).
struct Sample {
  std::uint32_t texel = 0;
  float wi[3] = {}, wo[3] = {};  // local frame (tangent, bitangent, normal), towards light / camera
  float value[3] = {};           // BRDF value per channel (1/sr); channels beyond the view's: 0
  float weight = 0;              // cos(theta_i) cos(theta_o), less where the lookup is uncertain
};
static_assert(sizeof(Sample) == 44);

struct ResampleStats {
  std::size_t seen_and_lit = 0;  // texels the depth maps say the view sees and lights
  std::size_t outside = 0;       // of those, projecting outside the frame
  std::size_t invalid = 0;       // on or next to a pixel that is not a measurement
  std::size_t dark = 0;          // below the noise floor
  std::size_t samples = 0;
};

// The samples of one view. `visibility` answers for the same texels (the planner's depth maps).
// Throws std::invalid_argument for an image or geometry that does not fit together.
std::vector<Sample> resample_view(const std::vector<geometry::Texel>& texels, const geometry::Visibility& visibility,
                                  const ViewGeometry& view, const RadianceImage& image, const ResampleOptions& options,
                                  ResampleStats* stats = nullptr);

}  // namespace gonio::fit
