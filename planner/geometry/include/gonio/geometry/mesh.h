#pragma once
// Triangle meshes of the objects to be measured: loading (OBJ, PLY, OFF, STL) and the bundled
// procedural shapes.

#include <array>
#include <cstddef>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products of Vector3d

#include "gonio/base/names.h"

namespace gonio::geometry {

struct Mesh {
  std::vector<Eigen::Vector3d> positions;
  std::vector<std::array<int, 3>> triangles;  // counter-clockwise seen from outside
  // Shading normals per triangle corner (3 per triangle): faces around a vertex averaged
  // within the crease angle, so smooth surfaces are smooth and edges stay sharp.
  std::vector<Eigen::Vector3d> corner_normals;
  // Texture coordinates per triangle corner; empty when the mesh has none.
  std::vector<Eigen::Vector2d> corner_uvs;

  // What load_mesh tolerated and dropped: triangles of (numerically) zero area, and triangles
  // repeating an earlier one's corner positions in the same order (the reverse order, a sheet's
  // other side, is kept).
  std::size_t degenerate_triangles = 0;
  std::size_t duplicate_triangles = 0;

  bool has_uvs() const { return !corner_uvs.empty(); }
  double area() const;
  // For people: "" when nothing was dropped, else e.g. "dropped 1999 duplicate triangles".
  std::string load_note() const;
};

class MeshError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Reads OBJ, PLY (ascii or binary), OFF (ascii) or STL (ascii or binary), in time and memory
// proportional to the file's size. Polygons are fanned into triangles; non-manifold edges and
// open boundaries are fine; zero-area and duplicate triangles are dropped and counted (above).
// Anything else wrong is refused, never repaired: throws MeshError naming the file, the line
// (or byte offset) and the element, e.g. a count the file cannot hold, a missing end_header, a
// coordinate not finite or above 1e12 in magnitude, a vertex index out of range, fewer or more
// vertices or faces than the header declares. Vertices and faces are numbered as the format
// numbers them (OFF, PLY from 0; OBJ from 1).
Mesh load_mesh(const std::filesystem::path& path);

// The built-in shapes' names ("sphere", "torus"): no file of such a name is ever read.
bool is_builtin_mesh(std::string_view name);
// "sphere" (an icosphere, convex), "torus" (non-convex, shadows itself), or a file path.
Mesh load_mesh_or_builtin(std::string_view name);
Mesh make_sphere(int subdivisions = 4);
Mesh make_torus(double major = 1.0, double minor = 0.4, int rings = 48, int sides = 24);

// Recomputes corner normals from the geometry with the given crease angle (radians).
void compute_corner_normals(Mesh& mesh, double crease_angle);

// The axis a mesh file calls up. gonio's object frame has z up, along the turntable's axis;
// OBJ and glTF files usually have y up.
enum class UpAxis { z, y };
inline constexpr std::pair<UpAxis, std::string_view> kUpAxisNames[] = {{UpAxis::z, "z"}, {UpAxis::y, "y"}};
constexpr const auto& enum_names(UpAxis) {
  return kUpAxisNames;
}
// Turns a mesh whose file has `up` as its up axis so that z is up, then by `turn` radians about
// z (where the object's +x faces at turntable angle 0).
void orient_mesh(Mesh& mesh, UpAxis up, double turn);

// Moves the mesh into its object frame: bounding sphere centred at the origin, radius 1.
// Returns the radius it had (a length in the mesh's own unit).
double normalise_to_unit_sphere(Mesh& mesh);

}  // namespace gonio::geometry
