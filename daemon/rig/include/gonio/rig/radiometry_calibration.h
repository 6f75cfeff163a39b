#pragma once
// `gonio rig radiometry`: the gantry photographs a diffuse reference of known albedo from views
// around it, and the views' samples give the camera's radiometric scale (fit/radiometry.h).

#include <string>

#include "gonio/fit/radiometry.h"
#include "gonio/geometry/object.h"
#include "gonio/rig/rig_views.h"

namespace gonio::rig {

struct RadiometryOptions {
  AroundOptions views = {.views = 6, .elevations = {0.26, 0.70}, .light_apart = 0.5, .hdr = {}};
  int atlas = 128;  // the reference's texels per side
  std::string validate() const;
};

// Throws std::invalid_argument for bad options, an uncalibrated camera or light, or no view with
// samples, and the devices' errors.
fit::RadiometryCalibration calibrate_radiometry(Rig& rig, const geometry::ObjectSpec& reference, double albedo,
                                                const RadiometryOptions& options = {});

}  // namespace gonio::rig
