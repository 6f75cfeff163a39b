#include "gonio/gpu/renderer.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

#include <Eigen/Geometry>

#include "gl.h"
#include "gonio/geometry/visibility.h"
#include "gonio_shaders.h"
#include "projection.h"

namespace gonio::gpu {

namespace {
constexpr int kShadowResolution = 2048;
// Slope-scaled shadow bias in shadow-map pixels, as the planner's depth maps use.
constexpr float kBiasConstant = 1.0f, kBiasSlope = 1.5f;
}  // namespace

struct Renderer::Impl {
  std::unique_ptr<GlContext> context;
  Program depth, shade;
  Buffer vertices;
  VertexArray vao;
  GLsizei vertex_count = 0;
  int atlas_resolution = 0;
  std::vector<int> texel_at;  // the atlas's pixels holding surface, for filling the gaps
  Texture parameters, texel_triangle, shadow_color, image_color, image_masks, image_position, image_normal;
  Renderbuffer shadow_depth, image_depth;
  Framebuffer shadow_fb, image_fb;
  int image_w = 0, image_h = 0;

  void size_image(int w, int h) {
    if (w == image_w && h == image_h) return;
    GLuint t[4], rb, fb;
    glCreateTextures(GL_TEXTURE_2D, 4, t);
    image_color = Texture(t[0]);
    image_masks = Texture(t[1]);
    image_position = Texture(t[2]);
    image_normal = Texture(t[3]);
    glTextureStorage2D(t[0], 1, GL_R32F, w, h);
    glTextureStorage2D(t[1], 1, GL_RG8UI, w, h);
    glTextureStorage2D(t[2], 1, GL_RGBA32F, w, h);
    glTextureStorage2D(t[3], 1, GL_RGBA32F, w, h);
    glCreateRenderbuffers(1, &rb);
    image_depth = Renderbuffer(rb);
    glNamedRenderbufferStorage(rb, GL_DEPTH_COMPONENT32F, w, h);
    glCreateFramebuffers(1, &fb);
    image_fb = Framebuffer(fb);
    glNamedFramebufferTexture(fb, GL_COLOR_ATTACHMENT0, t[0], 0);
    glNamedFramebufferTexture(fb, GL_COLOR_ATTACHMENT1, t[1], 0);
    glNamedFramebufferTexture(fb, GL_COLOR_ATTACHMENT2, t[2], 0);
    glNamedFramebufferTexture(fb, GL_COLOR_ATTACHMENT3, t[3], 0);
    glNamedFramebufferRenderbuffer(fb, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, rb);
    const GLenum buffers[4] = {GL_COLOR_ATTACHMENT0, GL_COLOR_ATTACHMENT1, GL_COLOR_ATTACHMENT2, GL_COLOR_ATTACHMENT3};
    glNamedFramebufferDrawBuffers(fb, 4, buffers);
    if (glCheckNamedFramebufferStatus(fb, GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
      throw GpuError("the image framebuffer is incomplete");
    image_w = w;
    image_h = h;
    check_gl("sizing the image");
  }
};

Renderer::Renderer(const geometry::Mesh& mesh, const geometry::SurfaceAtlas& atlas) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  if (atlas.corner_uv.size() != 3 * mesh.triangles.size())
    throw std::invalid_argument("the atlas was not made for this mesh");
  m.context = GlContext::create();
  m.depth = make_program({{GL_VERTEX_SHADER, shaders::kDepthVert}, {GL_FRAGMENT_SHADER, shaders::kDepthFrag}},
                         "depth shaders");
  m.shade = make_program({{GL_VERTEX_SHADER, shaders::kRenderVert}, {GL_FRAGMENT_SHADER, shaders::kRenderFrag}},
                         "render shaders");

  // Per corner: position, shading normal, atlas uv.
  std::vector<float> v;
  v.reserve(mesh.triangles.size() * 3 * 8);
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
    for (int c = 0; c < 3; ++c) {
      const auto& p = mesh.positions[mesh.triangles[t][c]];
      const auto& n = mesh.corner_normals[3 * t + c];
      const auto& uv = atlas.corner_uv[3 * t + c];
      v.insert(v.end(),
               {float(p.x()), float(p.y()), float(p.z()), float(n.x()), float(n.y()), float(n.z()), uv.x(), uv.y()});
    }
  m.vertex_count = static_cast<GLsizei>(v.size() / 8);
  m.vertices = make_buffer(static_cast<GLsizeiptr>(v.size() * sizeof(float)), v.data(), GL_STATIC_DRAW);
  GLuint vao = 0;
  glCreateVertexArrays(1, &vao);
  m.vao = VertexArray(vao);
  glVertexArrayVertexBuffer(vao, 0, m.vertices.get(), 0, 8 * sizeof(float));
  for (GLuint a = 0; a < 3; ++a) {
    glEnableVertexArrayAttrib(vao, a);
    glVertexArrayAttribFormat(vao, a, a == 2 ? 2 : 3, GL_FLOAT, GL_FALSE, a * 3 * sizeof(float));
    glVertexArrayAttribBinding(vao, a, 0);
  }

  m.atlas_resolution = atlas.resolution;
  m.texel_at = atlas.texel_at;
  GLuint tex[3], rb, fb;
  glCreateTextures(GL_TEXTURE_2D, 3, tex);
  m.parameters = Texture(tex[0]);
  m.shadow_color = Texture(tex[1]);
  m.texel_triangle = Texture(tex[2]);
  glTextureStorage2D(tex[0], 1, GL_RGBA32F, atlas.resolution, atlas.resolution);
  glTextureStorage2D(tex[1], 1, GL_R32F, kShadowResolution, kShadowResolution);
  glTextureStorage2D(tex[2], 1, GL_R32I, atlas.resolution, atlas.resolution);
  // An integer texture is complete only with nearest filtering.
  glTextureParameteri(tex[2], GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTextureParameteri(tex[2], GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  std::vector<GLint> triangle_of(atlas.texel_at.size(), -1);
  for (std::size_t i = 0; i < triangle_of.size(); ++i)
    if (atlas.texel_at[i] >= 0) triangle_of[i] = atlas.texels[atlas.texel_at[i]].triangle;
  glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
  glTextureSubImage2D(tex[2], 0, 0, 0, atlas.resolution, atlas.resolution, GL_RED_INTEGER, GL_INT, triangle_of.data());
  glCreateRenderbuffers(1, &rb);
  m.shadow_depth = Renderbuffer(rb);
  glNamedRenderbufferStorage(rb, GL_DEPTH_COMPONENT32F, kShadowResolution, kShadowResolution);
  glCreateFramebuffers(1, &fb);
  m.shadow_fb = Framebuffer(fb);
  glNamedFramebufferTexture(fb, GL_COLOR_ATTACHMENT0, tex[1], 0);
  glNamedFramebufferRenderbuffer(fb, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, rb);
  if (glCheckNamedFramebufferStatus(fb, GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
    throw GpuError("the shadow framebuffer is incomplete");
  check_gl("setting up the renderer");
}

Renderer::~Renderer() = default;

void Renderer::set_parameters(std::span<const float> p) {
  const int R = impl_->atlas_resolution;
  if (p.size() != static_cast<std::size_t>(R) * R * 4)
    throw std::invalid_argument("the parameter map must hold 4 values per atlas pixel");
  // A fragment near a triangle's edge can land on an atlas pixel next to its texels (the gap
  // between the two triangles of a cell, a chart's rim): fill those from their neighbours.
  std::vector<float> map(p.begin(), p.end());
  std::vector<char> filled(static_cast<std::size_t>(R) * R);
  for (std::size_t i = 0; i < filled.size(); ++i) filled[i] = impl_->texel_at[i] >= 0;
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<char> next = filled;
    for (int y = 0; y < R; ++y)
      for (int x = 0; x < R; ++x) {
        const std::size_t i = static_cast<std::size_t>(y) * R + x;
        if (filled[i]) continue;
        for (int dy = -1; dy <= 1 && !next[i]; ++dy)
          for (int dx = -1; dx <= 1 && !next[i]; ++dx) {
            const int nx = x + dx, ny = y + dy;
            if (nx < 0 || ny < 0 || nx >= R || ny >= R) continue;
            const std::size_t j = static_cast<std::size_t>(ny) * R + nx;
            if (!filled[j]) continue;
            std::copy(&map[4 * j], &map[4 * j] + 4, &map[4 * i]);
            next[i] = 1;
          }
      }
    filled = std::move(next);
  }
  glTextureSubImage2D(impl_->parameters.get(), 0, 0, 0, R, R, GL_RGBA, GL_FLOAT, map.data());
  check_gl("uploading the parameter map");
}

void Renderer::set_uniform_parameters(const double beta[4]) {
  const int R = impl_->atlas_resolution;
  std::vector<float> p(static_cast<std::size_t>(R) * R * 4);
  for (std::size_t i = 0; i < p.size(); ++i) p[i] = static_cast<float>(beta[i % 4]);
  set_parameters(p);
}

void Renderer::draw(const PinholeCamera& camera, const PointLight& light) {
  if (auto why = camera.validate(); !why.empty()) throw std::invalid_argument(why);
  if (camera.distorted()) throw std::invalid_argument("the renderer draws ideal lenses only (distortion all 0)");
  const double d = light.position.norm();
  if (!(d > 1.0 + 1e-9) || !std::isfinite(d))
    throw std::invalid_argument("the light must lie outside the object's bounding sphere");
  if (!(light.intensity >= 0.0) || !std::isfinite(light.intensity))
    throw std::invalid_argument("the light's intensity must be a finite number >= 0");
  Impl& m = *impl_;

  // Shadow map: linear depth from the light, framing the unit sphere.
  aim_depth_program(m.depth, light.position);
  const GLuint dp = m.depth.get();
  auto v3 = [](GLuint prog, GLint loc, const Eigen::Vector3d& x) {
    glProgramUniform3f(prog, loc, float(x.x()), float(x.y()), float(x.z()));
  };
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glDisable(GL_CULL_FACE);
  glBindVertexArray(m.vao.get());
  glBindFramebuffer(GL_FRAMEBUFFER, m.shadow_fb.get());
  glViewport(0, 0, kShadowResolution, kShadowResolution);
  const float far[4] = {1e30f, 0, 0, 0};
  glClearNamedFramebufferfv(m.shadow_fb.get(), GL_COLOR, 0, far);
  glClearNamedFramebufferfi(m.shadow_fb.get(), GL_DEPTH_STENCIL, 0, 1.0f, 0);
  glUseProgram(dp);
  glDrawArrays(GL_TRIANGLES, 0, m.vertex_count);
  check_gl("rendering the shadow map");

  // The image.
  m.size_image(camera.width, camera.height);
  const GLuint sp = m.shade.get();
  set_matrix(m.shade, "clip_from_object",
             clip_from_view(camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height,
                            std::max(1e-3, camera.translation.z() - 1.01), camera.translation.z() + 1.01) *
                 view_from_object(camera.camera_from_object, camera.translation));
  v3(sp, uniform(m.shade, "camera_centre"), camera.centre());
  v3(sp, uniform(m.shade, "light_position"), light.position);
  glProgramUniform1f(sp, uniform(m.shade, "light_intensity"), float(light.intensity));
  glProgramUniform1f(sp, uniform(m.shade, "bias_constant"), kBiasConstant);
  glProgramUniform1f(sp, uniform(m.shade, "bias_slope"), kBiasSlope);
  glProgramUniform1i(sp, uniform(m.shade, "parameters"), 0);
  glProgramUniform1i(sp, uniform(m.shade, "light_depth"), 1);
  glProgramUniform1i(sp, uniform(m.shade, "texel_triangle"), 2);
  glBindTextureUnit(0, m.parameters.get());
  glBindTextureUnit(1, m.shadow_color.get());
  glBindTextureUnit(2, m.texel_triangle.get());
  glBindFramebuffer(GL_FRAMEBUFFER, m.image_fb.get());
  glViewport(0, 0, camera.width, camera.height);
  const float zero[4] = {0, 0, 0, 0};
  const GLuint zero_u[4] = {0, 0, 0, 0};
  glClearNamedFramebufferfv(m.image_fb.get(), GL_COLOR, 0, zero);
  glClearNamedFramebufferuiv(m.image_fb.get(), GL_COLOR, 1, zero_u);
  glClearNamedFramebufferfv(m.image_fb.get(), GL_COLOR, 2, zero);
  glClearNamedFramebufferfv(m.image_fb.get(), GL_COLOR, 3, zero);
  glClearNamedFramebufferfi(m.image_fb.get(), GL_DEPTH_STENCIL, 0, 1.0f, 0);
  glUseProgram(sp);
  glDrawArrays(GL_TRIANGLES, 0, m.vertex_count);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  check_gl("rendering the image");
}

namespace {
// The object and shadow masks of the image just drawn.
void read_masks(GLuint texture, std::size_t n, std::vector<std::uint8_t>& object, std::vector<std::uint8_t>& shadow) {
  std::vector<std::uint8_t> masks(2 * n);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glGetTextureImage(texture, 0, GL_RG_INTEGER, GL_UNSIGNED_BYTE, static_cast<GLsizei>(masks.size()), masks.data());
  object.resize(n);
  shadow.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    object[i] = masks[2 * i];
    shadow[i] = masks[2 * i + 1];
  }
}

// The first three of each pixel's four floats.
std::vector<float> read_xyz(GLuint texture, std::size_t n) {
  std::vector<float> rgba(4 * n), xyz(3 * n);
  glGetTextureImage(texture, 0, GL_RGBA, GL_FLOAT, static_cast<GLsizei>(rgba.size() * sizeof(float)), rgba.data());
  for (std::size_t i = 0; i < n; ++i) std::copy(&rgba[4 * i], &rgba[4 * i] + 3, &xyz[3 * i]);
  return xyz;
}
}  // namespace

RenderedImage Renderer::render(const PinholeCamera& camera, const PointLight& light) {
  draw(camera, light);
  RenderedImage out;
  out.width = camera.width;
  out.height = camera.height;
  const std::size_t n = static_cast<std::size_t>(camera.width) * camera.height;
  out.radiance.resize(n);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glGetTextureImage(impl_->image_color.get(), 0, GL_RED, GL_FLOAT, static_cast<GLsizei>(n * sizeof(float)),
                    out.radiance.data());
  read_masks(impl_->image_masks.get(), n, out.object, out.shadow);
  check_gl("reading the image back");
  return out;
}

SurfaceImage Renderer::surface(const PinholeCamera& camera, const PointLight& light) {
  draw(camera, light);
  SurfaceImage out;
  out.width = camera.width;
  out.height = camera.height;
  const std::size_t n = static_cast<std::size_t>(camera.width) * camera.height;
  read_masks(impl_->image_masks.get(), n, out.object, out.shadow);
  out.position = read_xyz(impl_->image_position.get(), n);
  out.normal = read_xyz(impl_->image_normal.get(), n);
  check_gl("reading the surface back");
  return out;
}

}  // namespace gonio::gpu
