#pragma once
// Which surface points a camera sees or a point light lights, from a position at finite
// distance (section 7.2).

#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "gonio/geometry/atlas.h"
#include "gonio/geometry/mesh.h"

namespace gonio::geometry {

// A view from `eye` towards the object-frame origin: unit forward, right and up, with z up in
// the image (x up where the view is vertical). Every depth map and reach test, on the CPU and
// the GPU, frames the object with it, so they agree pixel for pixel.
struct LookAt {
  Eigen::Vector3d eye, forward, right, up;
  explicit LookAt(const Eigen::Vector3d& e);
};

// One bit per texel of an atlas.
using TexelBits = std::vector<std::uint64_t>;

inline std::size_t texel_words(std::size_t texels) {
  return (texels + 63) / 64;
}

// A position as a key of the evaluators' per-position caches: equal only when bit-identical,
// as the discrete search reuses the very same positions.
struct PositionKey {
  double x, y, z;
  explicit PositionKey(const Eigen::Vector3d& p) : x(p.x()), y(p.y()), z(p.z()) {}
  bool operator==(const PositionKey&) const = default;
};
struct PositionKeyHash {
  std::size_t operator()(const PositionKey& k) const;
};

class Visibility {
 public:
  virtual ~Visibility() = default;
  // Sets the bit of every texel that faces `eye` within the angle whose cosine is cos_max and
  // that nothing occludes from it. out is resized to texel_words(texels).
  virtual void reachable_from(const Eigen::Vector3d& eye, double cos_max, TexelBits& out) const = 0;
};

// Nothing occludes: only the facing test (a one-pixel object, a convex patch).
class UnoccludedVisibility final : public Visibility {
 public:
  explicit UnoccludedVisibility(std::vector<Texel> texels) : texels_(std::move(texels)) {}
  void reachable_from(const Eigen::Vector3d& eye, double cos_max, TexelBits& out) const override;

 private:
  std::vector<Texel> texels_;
};

struct DepthMapOptions {
  int resolution = 512;  // of the square depth map, framing the unit bounding sphere
  // Depth tolerance in depth-map pixels: constant part and part per unit of tan(angle to the
  // normal), so sloped surfaces do not shadow themselves (slope-scaled bias).
  double bias_constant = 1.0;
  double bias_slope = 1.5;
};

// Shadow mapping: a perspective depth map of the mesh rendered from the position; a texel is
// unoccluded where its depth does not exceed the map's by more than the bias.
class DepthMapVisibility final : public Visibility {
 public:
  // mesh in the object frame (unit bounding sphere); texels from its atlas.
  DepthMapVisibility(const Mesh& mesh, const std::vector<Texel>& texels, DepthMapOptions options);
  void reachable_from(const Eigen::Vector3d& eye, double cos_max, TexelBits& out) const override;

 private:
  std::vector<Eigen::Vector3d> positions_;
  std::vector<std::array<int, 3>> triangles_;
  std::vector<Eigen::Vector3d> texel_position_, texel_normal_;
  DepthMapOptions options_;
};

// Occlusion rays (Embree) from each facing texel towards the position, through a bounding
// volume hierarchy of the mesh built once: a position's cost grows with the texels, and only
// with the logarithm of the triangles. The ray leaves from the texel nudged off its triangle's
// plane towards the position, so a surface does not shadow itself.
class RayVisibility final : public Visibility {
 public:
  // mesh in the object frame (unit bounding sphere); texels from its atlas. Throws
  // std::runtime_error where Embree cannot build the scene.
  RayVisibility(const Mesh& mesh, const std::vector<Texel>& texels);
  ~RayVisibility() override;
  RayVisibility(const RayVisibility&) = delete;
  RayVisibility& operator=(const RayVisibility&) = delete;
  void reachable_from(const Eigen::Vector3d& eye, double cos_max, TexelBits& out) const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Texels that a camera at `eye`, looking at the object-frame origin with a square image of
// full field of view `fov` (radians), has inside its image.
void inside_field_of_view(const std::vector<Texel>& texels, const Eigen::Vector3d& eye, double fov, TexelBits& bits);

}  // namespace gonio::geometry
