#pragma once
// The simulator's own settings: the [sim] table of a rig file, which the drivers leave unread.
// What the virtual camera photographs and how, the simulated lamp, the simulated drives'
// following error and the time scale. Strict like the rest of the file: an unknown key or a
// value out of range is refused naming the file, line and key.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "gonio/geometry/mesh.h"
#include "gonio/sim/materials.h"

namespace gonio::sim {

// The object on the simulated turntable: a mesh (file or "sphere" / "torus"), its ground-truth
// material (material_config.h has the forms), its bounding sphere's radius, centred over the
// turntable, the file's up axis and its turn about the turntable's axis.
struct SceneConfig {
  std::string mesh = "sphere";
  std::shared_ptr<const SceneMaterial> material = std::make_shared<const SceneMaterial>(SceneMaterial::named("mixed"));
  double radius = 0.1;  // metres
  geometry::UpAxis up = geometry::UpAxis::z;
  double turn = 0.0;  // radians
  // Where the object's centre stands from the rig's centre, in the turntable's frame, metres.
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
};

struct SimConfig {
  double time_scale = 1.0;          // simulated seconds per wall-clock second
  double camera_fov = 0.5236;       // the virtual camera's horizontal field of view, radians (30 deg)
  double lamp_intensity = 10.0;     // the simulated lamp's at full output, W/sr
  double following_error = 0.0349;  // lag at which a simulated drive reports a stall, radians (2 deg)
  SceneConfig scene;

  // The [sim] table of a rig file (defaults where it has none). Throws base::ConfigError.
  static SimConfig load(const std::filesystem::path& rig_file);
  static SimConfig parse(const std::string& text, const std::string& source_name);
};

}  // namespace gonio::sim
