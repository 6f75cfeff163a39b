#pragma once
#include <string_view>
// The object's surface sampled on a texture atlas: every valid texel is one surface point of
// the planner, with position, normal and the surface area it stands for (section 7.1).

#include <string>
#include <vector>

#include <Eigen/Core>

#include "gonio/base/names.h"
#include "gonio/geometry/mesh.h"

namespace gonio::geometry {

struct Texel {
  Eigen::Vector3d position;  // object frame
  Eigen::Vector3d normal;    // unit shading normal
  // Completes the local frame (tangent, bitangent, normal) in which the BRDF is evaluated.
  Eigen::Vector3d tangent, bitangent;
  double area = 0.0;  // surface area represented, object-frame units squared
  int x = 0, y = 0;   // atlas pixel (y = 0 is the top row of the image)
  int triangle = 0;
};

enum class UvSource {
  automatic,  // the mesh's UVs where they sample the surface evenly, else generated
  mesh,       // the mesh's UVs even where uneven; an error where they overlap or tile
  generated,  // always generated
};
inline constexpr std::pair<UvSource, std::string_view> kUvSourceNames[] = {
    {UvSource::automatic, "auto"}, {UvSource::mesh, "mesh"}, {UvSource::generated, "generated"}};
constexpr const auto& enum_names(UvSource) {
  return kUvSourceNames;
}

struct AtlasOptions {
  int resolution = 128;
  UvSource uv = UvSource::automatic;
  // Mesh UVs overlapping on more than this fraction of covered texels are not usable.
  double max_uv_overlap = 0.02;
  // Automatic use of mesh UVs also needs: at most this fraction of the surface area in
  // triangles that get no texel, ...
  double max_unsampled_area = 0.02;
  // ... and the area one texel stands for varying at most this much (90th / 10th percentile).
  double max_texel_area_spread = 16.0;
  // Without usable mesh UVs: a chart atlas (charts of like normal flattened by CGAL's LSCM,
  // packed with gutters), for maps a person exports; else the planner's layout below.
  bool charts = false;
  std::string validate() const;
};

struct SurfaceAtlas {
  int resolution = 0;
  std::vector<Texel> texels;
  std::vector<int> texel_at;  // resolution^2 entries, row-major: texel index or -1
  // Where each triangle corner lies on the atlas (3 per triangle; in [0,1]^2, y down like the
  // image rows), so that maps over the atlas can be textured onto the mesh. In a sampled layout
  // a triangle's three corners all point at one texel of the triangle.
  std::vector<Eigen::Vector2f> corner_uv;
  std::string source;  // how the layout was made, for people
  double area() const;
};

// Generated atlases (without `charts`) give each pair of triangles a square cell sized by their area; meshes with
// more triangles than that leaves room for are sampled area-uniformly instead, one point per
// texel. Throws MeshError when mesh UVs were demanded but cannot be used, or no texel is valid.
SurfaceAtlas build_atlas(const Mesh& mesh, const AtlasOptions& options);

}  // namespace gonio::geometry
