#pragma once
// OpenGL for gonio's GPU code: core prototypes (glvnd's libOpenGL exports them), checked calls,
// and move-only owners of GL objects.

#define GL_GLEXT_PROTOTYPES 1
#include <GL/glcorearb.h>

#include <string>

#include <Eigen/Core>
#include <glm/mat4x4.hpp>
#include <utility>

#include "gonio/gpu/context.h"

namespace gonio::gpu {

// Throws GpuError naming `what` if GL recorded an error since the last check.
void check_gl(const char* what);

// A GL object name with its deleter; moves, never copies.
template <void (*Delete)(GLuint)>
class GlName {
 public:
  GlName() = default;
  explicit GlName(GLuint id) : id_(id) {}
  ~GlName() { reset(); }
  GlName(GlName&& o) noexcept : id_(std::exchange(o.id_, 0)) {}
  GlName& operator=(GlName&& o) noexcept {
    if (this != &o) {
      reset();
      id_ = std::exchange(o.id_, 0);
    }
    return *this;
  }
  GlName(const GlName&) = delete;
  GlName& operator=(const GlName&) = delete;
  GLuint get() const { return id_; }
  void reset() {
    if (id_) Delete(id_);
    id_ = 0;
  }

 private:
  GLuint id_ = 0;
};

namespace detail {
inline void delete_buffer(GLuint id) {
  glDeleteBuffers(1, &id);
}
inline void delete_texture(GLuint id) {
  glDeleteTextures(1, &id);
}
inline void delete_framebuffer(GLuint id) {
  glDeleteFramebuffers(1, &id);
}
inline void delete_renderbuffer(GLuint id) {
  glDeleteRenderbuffers(1, &id);
}
inline void delete_vertex_array(GLuint id) {
  glDeleteVertexArrays(1, &id);
}
inline void delete_program(GLuint id) {
  glDeleteProgram(id);
}
}  // namespace detail

using Buffer = GlName<detail::delete_buffer>;
using Texture = GlName<detail::delete_texture>;
using Framebuffer = GlName<detail::delete_framebuffer>;
using Renderbuffer = GlName<detail::delete_renderbuffer>;
using VertexArray = GlName<detail::delete_vertex_array>;
using Program = GlName<detail::delete_program>;

Buffer make_buffer(GLsizeiptr bytes, const void* data, GLenum usage);
// Links a program from (stage, source) pairs; throws GpuError with the compiler's log.
Program make_program(std::initializer_list<std::pair<GLenum, const char*>> stages, const char* name);
GLint uniform(const Program& p, const char* name);

// Points the depth shaders (depth.vert) at `eye`, framing the unit bounding sphere as the
// planner's depth maps do. Throws std::invalid_argument for an eye inside the sphere.
void aim_depth_program(const Program& depth, const Eigen::Vector3d& eye);
// A 4 x 4 uniform, as float.
void set_matrix(const Program& program, const char* name, const glm::dmat4& m);

}  // namespace gonio::gpu
