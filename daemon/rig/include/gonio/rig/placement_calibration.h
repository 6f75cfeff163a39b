#pragma once
// The object's placement on the turntable, measured on the rig (`gonio rig placement`): the gantry photographs the
// object from views around it with the light beside the camera, each photograph's silhouette is cut from the
// background, and the fit's estimate_placement matches the mesh to them. The result is [object] offset_mm and
// turn_deg.

#include <string>
#include <vector>

#include "gonio/fit/placement.h"
#include "gonio/geometry/object.h"
#include "gonio/rig/rig_views.h"

namespace gonio::rig {

struct PlacementCalibration {
  fit::Placement placement;
  std::vector<fit::SilhouetteView> views;  // those taken, in order
  std::vector<std::string> skipped;        // views not taken, each saying why
  // Not empty where the best placement still leaves the silhouettes far apart (a mesh of the
  // wrong size or up axis, another object on the turntable): the placement is not to be trusted.
  std::string warning;
};

// Above this disagreement a calibration carries a warning.
inline constexpr double kPlacementDisagreementWarning = 0.08;

// The object as the scan's spec describes it, in metres and centred as the planner centres it,
// at any turn: what estimate_placement varies.
fit::MeshAtTurn mesh_at_turn(const geometry::ObjectSpec& object);

// The silhouette in an HDR capture: pixels clipped in every exposure count as object.
std::vector<std::uint8_t> silhouette_mask(const drivers::HdrImage& image);

// Moves the gantry through the views (the light just beyond the rig's minimum separation from
// the camera, so that what the camera sees is lit), photographs and measures; the spec's offset
// and turn are the first guess. Throws std::invalid_argument for bad options, an uncalibrated
// camera or fewer than three views taken, and the devices' errors.
PlacementCalibration calibrate_placement(Rig& rig, const geometry::ObjectSpec& object,
                                         const AroundOptions& options = {});

// "offset_mm = [x, y, z]" and "turn_deg = t" for the scan's [object] table.
std::string placement_toml(const fit::Placement& placement);

}  // namespace gonio::rig
