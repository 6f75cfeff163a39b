// Visibility by occlusion rays through Embree's BVH; Embree stays out of the public headers.

#include <embree3/rtcore.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>

#include "gonio/geometry/visibility.h"

namespace gonio::geometry {

namespace {

// Off the texel's own plane by this much (object frame, unit bounding sphere): far above float
// rounding at radius 1 (6e-8), far below a triangle of a 1M-triangle mesh (edges ~1e-3).
constexpr float kNudge = 2e-5f;
constexpr std::size_t kStream = 256;  // rays per occlusion query
constexpr std::size_t kHighQualityTriangles = 250'000;

void check(RTCDevice device, const char* what) {
  const RTCError e = rtcGetDeviceError(device);
  if (e != RTC_ERROR_NONE)
    throw std::runtime_error(std::string("Embree failed to ") + what + " (error " + std::to_string(e) + ")");
}

}  // namespace

struct RayVisibility::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  std::vector<Eigen::Vector3d> position, normal;  // texel position and shading normal
  std::vector<Eigen::Vector3f> plane;             // unit normal of the texel's triangle

  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

RayVisibility::RayVisibility(const Mesh& mesh, const std::vector<Texel>& texels) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.device = rtcNewDevice(nullptr);
  if (!m.device) throw std::runtime_error("Embree could not make a device (rtcNewDevice)");
  m.scene = rtcNewScene(m.device);
  // Measured on the subdivided bunny: a high-quality BVH costs 2.4x the build time and pays off
  // in traversal only where the hierarchy outgrows the caches (1M triangles: 1.6x the rays per
  // second; 61k: slower). Robust traversal, which keeps rays from slipping through shared edges,
  // cost 1.3-2x the time for a handful of texels.
  if (mesh.triangles.size() > kHighQualityTriangles) rtcSetSceneBuildQuality(m.scene, RTC_BUILD_QUALITY_HIGH);
  RTCGeometry g = rtcNewGeometry(m.device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                        3 * sizeof(float), mesh.positions.size()));
  auto* f = static_cast<unsigned*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                           3 * sizeof(unsigned), mesh.triangles.size()));
  check(m.device, "allocate the mesh's buffers");
  for (std::size_t i = 0; i < mesh.positions.size(); ++i)
    for (int k = 0; k < 3; ++k) v[3 * i + k] = static_cast<float>(mesh.positions[i][k]);
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k) f[3 * t + k] = static_cast<unsigned>(mesh.triangles[t][k]);
  rtcCommitGeometry(g);
  rtcAttachGeometry(m.scene, g);
  rtcReleaseGeometry(g);
  rtcCommitScene(m.scene);
  check(m.device, "build the mesh's BVH");

  m.position.reserve(texels.size());
  m.normal.reserve(texels.size());
  m.plane.reserve(texels.size());
  for (const Texel& t : texels) {
    m.position.push_back(t.position);
    m.normal.push_back(t.normal);
    Eigen::Vector3f n = t.normal.cast<float>();
    if (t.triangle >= 0 && static_cast<std::size_t>(t.triangle) < mesh.triangles.size()) {
      const auto& tri = mesh.triangles[t.triangle];
      const Eigen::Vector3d c =
          (mesh.positions[tri[1]] - mesh.positions[tri[0]]).cross(mesh.positions[tri[2]] - mesh.positions[tri[0]]);
      if (c.norm() > 0) n = c.normalized().cast<float>();
    }
    m.plane.push_back(n);
  }
}

RayVisibility::~RayVisibility() = default;

void RayVisibility::reachable_from(const Eigen::Vector3d& eye, double cos_max, TexelBits& out) const {
  const Impl& m = *impl_;
  const std::size_t n = m.position.size();
  out.assign(texel_words(n), 0);
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  // Rays that share an end point are not coherent enough for Embree's coherent stream mode:
  // the incoherent one was 2.5x as fast on the bunny.
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
  std::array<RTCRay, kStream> rays;
  std::array<std::size_t, kStream> which;
  const Eigen::Vector3f eye_f = eye.cast<float>();
  std::size_t count = 0;
  auto flush = [&] {
    rtcOccluded1M(m.scene, &context, rays.data(), static_cast<unsigned>(count), sizeof(RTCRay));
    for (std::size_t r = 0; r < count; ++r)
      if (rays[r].tfar >= 0.0f) out[which[r] >> 6] |= std::uint64_t{1} << (which[r] & 63);
    count = 0;
  };
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d to_eye = eye - m.position[i];
    const double dist = to_eye.norm();
    if (!(to_eye.dot(m.normal[i]) / dist > cos_max)) continue;
    // To the side of the triangle's plane that faces the position.
    const Eigen::Vector3f side = to_eye.cast<float>().dot(m.plane[i]) >= 0 ? m.plane[i] : -m.plane[i];
    const Eigen::Vector3f o = m.position[i].cast<float>() + kNudge * side;
    const Eigen::Vector3f d = eye_f - o;
    RTCRay& ray = rays[count];
    ray.org_x = o.x();
    ray.org_y = o.y();
    ray.org_z = o.z();
    ray.tnear = 0.0f;
    ray.dir_x = d.x();
    ray.dir_y = d.y();
    ray.dir_z = d.z();
    ray.time = 0.0f;
    ray.tfar = 1.0f;  // the position itself: nothing of the mesh lies beyond it
    ray.mask = 0xFFFFFFFFu;
    ray.id = static_cast<unsigned>(count);
    ray.flags = 0;
    which[count++] = i;
    if (count == kStream) flush();
  }
  if (count) flush();
}

}  // namespace gonio::geometry
