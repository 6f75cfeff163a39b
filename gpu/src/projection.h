#pragma once
// GL's clip space from the object's frame, built with GLM, so each shader takes one matrix.
// Views follow OpenCV (x right, y down, z forward, in front at z > 0); depth is GL's hyperbolic
// one over [near, far]; image row 0 lands at the framebuffer's bottom, so rows read back in
// image order.

#include <Eigen/Core>
#include <glm/mat4x4.hpp>

namespace gonio::gpu {

// A pinhole of focal lengths fx, fy and principal point cx, cy (pixels) on a width x height image.
inline glm::dmat4 clip_from_view(double fx, double fy, double cx, double cy, int width, int height, double near,
                                 double far) {
  glm::dmat4 p(0.0);  // GLM is column-major: p[column][row]
  p[0][0] = 2.0 * fx / width;
  p[2][0] = 2.0 * cx / width - 1.0;
  p[1][1] = 2.0 * fy / height;
  p[2][1] = 2.0 * cy / height - 1.0;
  p[2][2] = (far + near) / (far - near);
  p[3][2] = -2.0 * far * near / (far - near);
  p[2][3] = 1.0;  // w: the depth along the view axis
  return p;
}

// x_view = rotation * x_object + translation.
inline glm::dmat4 view_from_object(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation) {
  glm::dmat4 v(1.0);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) v[c][r] = rotation(r, c);
    v[3][r] = translation[r];
  }
  return v;
}

}  // namespace gonio::gpu
