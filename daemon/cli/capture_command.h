#pragma once
#include <string>

#include "gonio/rig/rig.h"

namespace gonio::cli {

struct CaptureOptions {
  std::string out;        // F.png (one frame, raw values) or, with hdr, F.exr (radiance)
  bool hdr = false;       // a bracket of 5 exposures (x1/16 ... x16) merged, dark frames subtracted
  bool dark = false;      // with the light off
  double exposure = 0.0;  // seconds; 0: the configuration's
};

// Writes the image and F.json (exposure, gain, frame id, pose, light). Throws on bad input or
// a camera or light fault.
int run_capture(rig::Rig& rig, const CaptureOptions& options);

// Recovers the camera's response curve (see rig::save_response) into `out`.
int run_response(rig::Rig& rig, const std::string& out, double exposure);

}  // namespace gonio::cli
