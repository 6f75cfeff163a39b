#include "gonio/geometry/visibility.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>

namespace gonio::geometry {

namespace {

inline void set_bit(TexelBits& b, std::size_t i) {
  b[i >> 6] |= std::uint64_t{1} << (i & 63);
}

}  // namespace

LookAt::LookAt(const Eigen::Vector3d& e) : eye(e) {
  forward = (-e).normalized();
  const Eigen::Vector3d hint = std::abs(forward.z()) < 0.99 ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitX();
  right = forward.cross(hint).normalized();
  up = right.cross(forward);
}

std::size_t PositionKeyHash::operator()(const PositionKey& k) const {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a over the coordinates' bits
  for (double d : {k.x, k.y, k.z}) {
    std::uint64_t b;
    std::memcpy(&b, &d, sizeof b);
    h = (h ^ b) * 1099511628211ull;
  }
  return h;
}

void UnoccludedVisibility::reachable_from(const Eigen::Vector3d& eye, double cos_max, TexelBits& out) const {
  out.assign(texel_words(texels_.size()), 0);
  for (std::size_t i = 0; i < texels_.size(); ++i) {
    const Eigen::Vector3d d = (eye - texels_[i].position).normalized();
    if (d.dot(texels_[i].normal) > cos_max) set_bit(out, i);
  }
}

DepthMapVisibility::DepthMapVisibility(const Mesh& mesh, const std::vector<Texel>& texels, DepthMapOptions options)
    : positions_(mesh.positions), triangles_(mesh.triangles), options_(options) {
  if (options_.resolution < 16) throw std::invalid_argument("depth map resolution must be >= 16");
  texel_position_.reserve(texels.size());
  texel_normal_.reserve(texels.size());
  for (const auto& t : texels) {
    texel_position_.push_back(t.position);
    texel_normal_.push_back(t.normal);
  }
}

void DepthMapVisibility::reachable_from(const Eigen::Vector3d& eye, double cos_max, TexelBits& out) const {
  const double distance = eye.norm();
  if (!(distance > 1.0 + 1e-9))
    throw std::invalid_argument("a camera or light position lies inside the object's bounding sphere");
  const LookAt cam(eye);
  const int W = options_.resolution;
  // Frame the unit sphere exactly: tan of the half-angle subtended by it.
  const double tan_half = 1.0 / std::sqrt(distance * distance - 1.0);
  const double to_pixel = 0.5 * W / tan_half;
  const double near = distance - 1.0;

  // Rasterise linear depth; 1/z is affine in the image, so interpolate that.
  std::vector<float> depth(static_cast<std::size_t>(W) * W, std::numeric_limits<float>::infinity());
  std::vector<Eigen::Vector3d> proj(positions_.size());  // pixel x, pixel y, 1/z
  for (std::size_t v = 0; v < positions_.size(); ++v) {
    const Eigen::Vector3d q = positions_[v] - eye;
    const double z = std::max(q.dot(cam.forward), 1e-3 * near);
    proj[v] = {0.5 * W + q.dot(cam.right) / z * to_pixel, 0.5 * W - q.dot(cam.up) / z * to_pixel, 1.0 / z};
  }
  for (const auto& tri : triangles_) {
    const Eigen::Vector3d &a = proj[tri[0]], &b = proj[tri[1]], &c = proj[tri[2]];
    const double det = (b.x() - a.x()) * (c.y() - a.y()) - (c.x() - a.x()) * (b.y() - a.y());
    if (std::abs(det) < 1e-12) continue;  // edge-on: covers no pixel centre
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({a.x(), b.x(), c.x()}))));
    const int x1 = std::min(W - 1, static_cast<int>(std::ceil(std::max({a.x(), b.x(), c.x()}))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({a.y(), b.y(), c.y()}))));
    const int y1 = std::min(W - 1, static_cast<int>(std::ceil(std::max({a.y(), b.y(), c.y()}))));
    const double inv = 1.0 / det;
    for (int y = y0; y <= y1; ++y) {
      const double py = y + 0.5;
      for (int x = x0; x <= x1; ++x) {
        const double px = x + 0.5;
        const double l1 = ((px - a.x()) * (c.y() - a.y()) - (c.x() - a.x()) * (py - a.y())) * inv;
        const double l2 = ((b.x() - a.x()) * (py - a.y()) - (px - a.x()) * (b.y() - a.y())) * inv;
        const double l0 = 1.0 - l1 - l2;
        if (l0 < 0 || l1 < 0 || l2 < 0) continue;
        const float z = static_cast<float>(1.0 / (l0 * a.z() + l1 * b.z() + l2 * c.z()));
        float& d = depth[static_cast<std::size_t>(y) * W + x];
        d = std::min(d, z);
      }
    }
  }

  out.assign(texel_words(texel_position_.size()), 0);
  const double pixel_angle = tan_half * 2.0 / W;  // world size of a pixel per unit depth
  for (std::size_t i = 0; i < texel_position_.size(); ++i) {
    const Eigen::Vector3d to_eye = eye - texel_position_[i];
    const double dist = to_eye.norm();
    const double cosine = to_eye.dot(texel_normal_[i]) / dist;
    if (!(cosine > cos_max)) continue;
    const Eigen::Vector3d q = -to_eye;
    const double z = q.dot(cam.forward);
    const int x = static_cast<int>(std::floor(0.5 * W + q.dot(cam.right) / z * to_pixel));
    const int y = static_cast<int>(std::floor(0.5 * W - q.dot(cam.up) / z * to_pixel));
    if (x < 0 || y < 0 || x >= W || y >= W) continue;
    const double tan_angle = std::sqrt(std::max(0.0, 1.0 - cosine * cosine)) / cosine;
    const double bias = z * pixel_angle * (options_.bias_constant + options_.bias_slope * tan_angle);
    if (z <= depth[static_cast<std::size_t>(y) * W + x] + bias) set_bit(out, i);
  }
}

void inside_field_of_view(const std::vector<Texel>& texels, const Eigen::Vector3d& eye, double fov, TexelBits& bits) {
  const LookAt cam(eye);
  const double t = std::tan(0.5 * fov);
  bits.assign(texel_words(texels.size()), 0);
  for (std::size_t i = 0; i < texels.size(); ++i) {
    const Eigen::Vector3d q = texels[i].position - eye;
    const double z = q.dot(cam.forward);
    if (z <= 0) continue;
    if (std::abs(q.dot(cam.right)) <= t * z && std::abs(q.dot(cam.up)) <= t * z) set_bit(bits, i);
  }
}

}  // namespace gonio::geometry
