#include "gonio/geometry/object.h"

#include <cmath>
#include <stdexcept>

#include "gonio/base/names.h"

namespace gonio::geometry {

namespace {

double metres_per_unit(const std::string& units) {
  if (units == "mm") return 1e-3;
  if (units == "cm") return 1e-2;
  if (units == "m") return 1.0;
  if (units == "in") return 0.0254;
  return 0.0;
}

bool builtin(const std::string& mesh) {
  return mesh == "sphere" || mesh == "torus";
}

// The message of a parser's std::invalid_argument, or empty where it accepts `text`.
template <class Parse>
std::string refusal(Parse parse, const std::string& text) {
  try {
    parse(text);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return {};
}
}  // namespace

std::optional<base::Problem> ObjectSpec::validate() const {
  if (mesh.empty()) return base::Problem{"mesh", "is required"};
  if (metres_per_unit(units) == 0.0) return base::Problem{"units", "must be mm, cm, m or in, not '" + units + "'"};
  if (auto why = refusal(base::parse_enum<geometry::UpAxis>, up); !why.empty()) return base::Problem{"up", why};
  if (!std::isfinite(turn)) return base::Problem{"turn_deg", "must be a finite number"};
  if (!(radius >= 0.0 && radius < 10.0)) return base::Problem{"radius_mm", "must lie in (0, 10000) mm"};
  return std::nullopt;
}

LoadedObject load_object(const ObjectSpec& spec) {
  if (auto p = spec.validate()) throw std::invalid_argument(p->key + " " + p->message);
  LoadedObject o;
  o.mesh = geometry::load_mesh_or_builtin(spec.mesh);
  geometry::orient_mesh(o.mesh, base::parse_enum<geometry::UpAxis>(spec.up), spec.turn);
  if (spec.radius > 0) {
    o.radius = spec.radius;
  } else if (!builtin(spec.mesh)) {
    geometry::Mesh copy = o.mesh;
    o.radius = geometry::normalise_to_unit_sphere(copy) * metres_per_unit(spec.units);
  }
  return o;
}

}  // namespace gonio::geometry
