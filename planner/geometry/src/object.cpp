#include "gonio/geometry/object.h"

#include <cmath>
#include <stdexcept>

namespace gonio::geometry {

double metres_per(LengthUnit unit) {
  switch (unit) {
    case LengthUnit::mm:
      return 1e-3;
    case LengthUnit::cm:
      return 1e-2;
    case LengthUnit::m:
      return 1.0;
    case LengthUnit::in:
      return 0.0254;
  }
  return 0.0;
}

std::optional<base::Problem> ObjectSpec::validate() const {
  if (mesh.empty()) return base::Problem{"mesh", "is required"};
  if (!std::isfinite(turn)) return base::Problem{"turn_deg", "must be a finite number"};
  if (!(radius >= 0.0 && radius < 10.0)) return base::Problem{"radius_mm", "must lie in (0, 10000) mm"};
  return std::nullopt;
}

LoadedObject load_object(const ObjectSpec& spec) {
  if (auto p = spec.validate()) throw std::invalid_argument(p->key + " " + p->message);
  LoadedObject o;
  o.mesh = geometry::load_mesh_or_builtin(spec.mesh);
  orient_mesh(o.mesh, spec.up, spec.turn);
  if (spec.radius > 0) {
    o.radius = spec.radius;
  } else if (!is_builtin_mesh(spec.mesh)) {
    geometry::Mesh copy = o.mesh;
    o.radius = normalise_to_unit_sphere(copy) * metres_per(spec.units);
  }
  return o;
}

}  // namespace gonio::geometry
