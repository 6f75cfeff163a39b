#pragma once
// Where the object stands on the turntable: the offset of its centre from the rig's centre (the
// point the arms aim at) and its turn about the turntable's axis, found by matching the mesh's
// silhouette to the silhouettes in photographs taken from known poses. The object is taken to
// stand upright as its mesh says (`up`); only its position and turn are unknown.

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "gonio/geometry/mesh.h"
#include "gonio/geometry/pinhole_camera.h"

namespace gonio::fit {

// One photograph's silhouette: 1 where the object is, camera.width x camera.height, row-major;
// the camera in the turntable's frame (metres), as the rig placed it.
struct SilhouetteView {
  geometry::PinholeCamera camera;
  std::vector<std::uint8_t> mask;
};

// The object's mesh in metres, centred as gonio centres it, at a turn about +z (radians).
using MeshAtTurn = std::function<geometry::Mesh(double turn)>;

struct PlacementOptions {
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // the first guess, metres
  double turn = 0.0;                                 // the first guess, radians
  int turn_steps = 24;                               // turns tried over the full circle before refining
  // Below this relative spread of the silhouettes' disagreement over the tried turns, the turn
  // is left at the guess: the shape is symmetric about the axis, and any turn fits it.
  double symmetric_spread = 0.05;
  std::uint64_t seed = 1;  // the refinement's random simplex
  std::string validate() const;
};

struct Placement {
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // metres, in the turntable's frame at angle 0
  double turn = 0.0;                                 // radians
  bool turn_determined = true;                       // false: the silhouettes do not depend on the turn
  // Pixels where the mesh's silhouette and the photograph's disagree, over the photograph's
  // silhouette pixels: all views, and each.
  double disagreement = 0.0;
  std::vector<double> per_view;
  int evaluations = 0;
};

// The mask a mesh at this placement covers in `camera` (a pixel where its centre is inside a
// projected triangle).
std::vector<std::uint8_t> silhouette_of(const geometry::Mesh& mesh_m, const Eigen::Vector3d& offset,
                                        const geometry::PinholeCamera& camera);

// Throws std::invalid_argument naming the problem: no views, a mask of the wrong size, an
// empty one, bad options.
Placement estimate_placement(const MeshAtTurn& mesh_at_turn, std::span<const SilhouetteView> views,
                             const PlacementOptions& options = {});

// Object against a dark background in a radiance image (the light beside the camera, so what
// the camera sees of the object is lit): Otsu's threshold on log radiance. Throws
// std::invalid_argument where the image has no two levels to tell apart.
std::vector<std::uint8_t> silhouette_mask(std::span<const float> radiance);

}  // namespace gonio::fit
