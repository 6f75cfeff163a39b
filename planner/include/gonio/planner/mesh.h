#pragma once
// Triangle meshes of the objects to be measured: loading (OBJ, PLY, OFF, STL through OpenMesh)
// and the bundled procedural shapes.

#include <array>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products of Vector3d

namespace gonio::planner {

struct Mesh {
  std::vector<Eigen::Vector3d> positions;
  std::vector<std::array<int, 3>> triangles;  // counter-clockwise seen from outside
  // Shading normals per triangle corner (3 per triangle): faces around a vertex averaged
  // within the crease angle, so smooth surfaces are smooth and edges stay sharp.
  std::vector<Eigen::Vector3d> corner_normals;
  // Texture coordinates per triangle corner; empty when the mesh has none.
  std::vector<Eigen::Vector2d> corner_uvs;

  bool has_uvs() const { return !corner_uvs.empty(); }
  double area() const;
};

class MeshError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Reads OBJ, PLY, OFF or STL. Non-manifold faces are kept (their vertices duplicated), open
// boundaries are fine, degenerate triangles are dropped. Throws MeshError naming the file and
// the problem: missing, unreadable, no faces, non-finite coordinates.
Mesh load_mesh(const std::filesystem::path& path);

// "sphere" (an icosphere, convex), "torus" (non-convex, shadows itself), or a file path.
Mesh load_mesh_or_builtin(std::string_view name);
Mesh make_sphere(int subdivisions = 4);
Mesh make_torus(double major = 1.0, double minor = 0.4, int rings = 48, int sides = 24);

// Recomputes corner normals from the geometry with the given crease angle (radians).
void compute_corner_normals(Mesh& mesh, double crease_angle);

// The axis a mesh file calls up. gonio's object frame has z up, along the turntable's axis;
// OBJ and glTF files usually have y up.
enum class UpAxis { z, y };
// "z" or "y"; throws std::invalid_argument naming the choices.
UpAxis parse_up_axis(std::string_view name);
// Turns a mesh whose file has `up` as its up axis so that z is up, then by `turn` radians about
// z (where the object's +x faces at turntable angle 0).
void orient_mesh(Mesh& mesh, UpAxis up, double turn);

// Moves the mesh into its object frame: bounding sphere centred at the origin, radius 1.
// Returns the radius it had (a length in the mesh's own unit).
double normalise_to_unit_sphere(Mesh& mesh);

}  // namespace gonio::planner
