#pragma once
// The object a scan measures, as a scan file or the API describes it, and its mesh loaded from that.

#include <optional>
#include <string>
#include <utility>

#include <Eigen/Core>

#include "gonio/base/errors.h"
#include "gonio/geometry/mesh.h"

namespace gonio::geometry {

// A mesh file's length unit.
enum class LengthUnit { mm, cm, m, in };
inline constexpr std::pair<LengthUnit, std::string_view> kLengthUnitNames[] = {
    {LengthUnit::mm, "mm"}, {LengthUnit::cm, "cm"}, {LengthUnit::m, "m"}, {LengthUnit::in, "in"}};
constexpr const auto& enum_names(LengthUnit) {
  return kLengthUnitNames;
}
double metres_per(LengthUnit unit);

// The object of a scan: its mesh, the mesh file's length unit and up axis, and how it stands on
// the turntable (its bounding sphere's centre over the turntable's axis, at the arms' centre).
struct ObjectSpec {
  std::string mesh;  // a file (OBJ, PLY, OFF, STL) or a built-in shape (sphere, torus)
  LengthUnit units = LengthUnit::mm;
  UpAxis up = UpAxis::z;  // y: the OBJ and glTF convention
  double turn = 0.0;      // about the turntable's axis at turntable angle 0, radians
  double radius = 0.0;    // the bounding sphere's radius, metres; 0: from the mesh and its units
  // Where its centre (the centre of its bounding box, turned by `turn` and upright by `up`)
  // stands from the rig's centre (the arms' aim), in the turntable's frame, metres: it turns
  // with the turntable. `gonio rig placement` measures it with `turn`; a new turn moves the
  // box's centre on the object, so measure both again.
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  // What is wrong (key and message), or nothing.
  std::optional<base::Problem> validate() const;
};

struct LoadedObject {
  geometry::Mesh mesh;  // oriented (z up, turned), in the file's units
  double radius = 0.0;  // metres; 0 for a built-in shape whose size was not given
};
// Throws MeshError for a mesh that cannot be read, std::invalid_argument for a bad spec.
LoadedObject load_object(const ObjectSpec& spec);

}  // namespace gonio::geometry
