#pragma once
// Views around the object that the rig's own calibrations take (`gonio rig placement`,
// `gonio rig radiometry`): the turntable in even steps, the camera at alternating elevations, the
// light beside it at the same elevation; each an HDR capture at the gantry's pose.

#include <functional>
#include <string>
#include <vector>

#include "gonio/fit/resample.h"
#include "gonio/geometry/pinhole_camera.h"
#include "gonio/motion/kinematics.h"
#include "gonio/rig/rig.h"

namespace gonio::rig {

struct AroundOptions {
  int views = 8;  // turntable angles, evenly around
  // The camera's elevations, taken in turn; each clamped into the camera arm's soft limits.
  std::vector<double> elevations = {0.26, 0.70};  // radians (15 and 40 degrees)
  // The light's angle from the camera (seen from the rig's centre) beyond the rig's minimum
  // separation.
  double light_apart = 0.09;  // radians (5 degrees)
  HdrSettings hdr;            // exposure 0: the rig's [camera] exposure_ms
  std::string validate() const;
};

struct AroundView {
  std::string name;  // "view K", for messages
  drivers::RigPose pose;
  geometry::PinholeCamera camera;  // the calibrated camera there, in the rig's frame, metres
  HdrCapture capture;
};

// A calibration's intrinsics and distortion as the planner's camera model (its pose: none yet).
geometry::PinholeCamera pinhole(const drivers::CameraCalibration& calibration);
// The calibrated camera's. Throws std::invalid_argument where it is not calibrated.
geometry::PinholeCamera calibrated_intrinsics(Rig& rig);

// Connects, opens the devices, and calls `take` with each view taken, in order; returns the views
// not taken, each saying why (out of reach, unsafe). A fault ends it with the fault's exception;
// a frame not of the calibration's size with std::invalid_argument.
std::vector<std::string> capture_around(Rig& rig, const AroundOptions& options,
                                        const std::function<void(AroundView&)>& take);

// The azimuth step that puts two directions at this elevation `separation` apart (radians); NaN
// where none does (the elevation too steep).
double azimuth_apart(double separation, double elevation);

// An HDR capture as the resampler reads it: radiance in calibrated units (counts per second over
// counts_per_radiance), a Bayer mosaic demosaiced, a pixel valid where each of its values is.
fit::RadianceImage radiance_image(const drivers::HdrImage& image, double counts_per_radiance);

}  // namespace gonio::rig
