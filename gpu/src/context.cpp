#include "gonio/gpu/context.h"

#define EGL_EGLEXT_PROTOTYPES 1
#include <EGL/egl.h>
#include <EGL/eglext.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>
#include <stdexcept>
#include <vector>

#include <glm/gtc/type_ptr.hpp>

#include "gl.h"
#include "gonio/geometry/visibility.h"
#include "projection.h"

namespace gonio::gpu {

namespace {

std::string egl_error(const char* what) {
  std::ostringstream s;
  s << what << " failed (EGL error 0x" << std::hex << eglGetError() << ")";
  return s.str();
}

bool has_extension(const char* list, const char* name) {
  if (!list) return false;
  const std::size_t n = std::strlen(name);
  for (const char* p = std::strstr(list, name); p; p = std::strstr(p + 1, name))
    if ((p == list || p[-1] == ' ') && (p[n] == ' ' || p[n] == '\0')) return true;
  return false;
}

// A 4.3 core context on an initialised display, or an error message.
EGLContext make_context(EGLDisplay display, std::string& why) {
  EGLint major = 0, minor = 0;
  if (!eglInitialize(display, &major, &minor)) {
    why = egl_error("eglInitialize");
    return EGL_NO_CONTEXT;
  }
  if (!has_extension(eglQueryString(display, EGL_EXTENSIONS), "EGL_KHR_no_config_context") &&
      !(major > 1 || (major == 1 && minor >= 5))) {
    why = "no EGL_KHR_no_config_context";
    eglTerminate(display);
    return EGL_NO_CONTEXT;
  }
  if (!eglBindAPI(EGL_OPENGL_API)) {
    why = egl_error("eglBindAPI(OpenGL)");
    eglTerminate(display);
    return EGL_NO_CONTEXT;
  }
  const EGLint attributes[] = {
      EGL_CONTEXT_MAJOR_VERSION,           4,       EGL_CONTEXT_MINOR_VERSION, 3, EGL_CONTEXT_OPENGL_PROFILE_MASK,
      EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
  EGLContext context = eglCreateContext(display, EGL_NO_CONFIG_KHR, EGL_NO_CONTEXT, attributes);
  if (context == EGL_NO_CONTEXT) {
    why = egl_error("eglCreateContext(OpenGL 4.3 core)");
    eglTerminate(display);
    return EGL_NO_CONTEXT;
  }
  if (!eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context)) {
    why = egl_error("eglMakeCurrent");
    eglDestroyContext(display, context);
    eglTerminate(display);
    return EGL_NO_CONTEXT;
  }
  return context;
}

}  // namespace

void check_gl(const char* what) {
  const GLenum e = glGetError();
  if (e == GL_NO_ERROR) return;
  std::ostringstream s;
  s << "OpenGL error 0x" << std::hex << e << " in " << what;
  while (glGetError() != GL_NO_ERROR) {
  }
  throw GpuError(s.str());
}

GlContext::GlContext(void* display, void* context, std::string description, bool software)
    : display_(display), context_(context), description_(std::move(description)), software_(software) {}

GlContext::~GlContext() {
  // Only this context: another one may be current here, and the display (one per device, shared
  // by every context in the process) stays initialised for them.
  if (eglGetCurrentContext() == context_) eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  eglDestroyContext(display_, context_);
}

void GlContext::make_current() const {
  if (!eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_)) throw GpuError(egl_error("eglMakeCurrent"));
}

std::unique_ptr<GlContext> GlContext::create() {
  std::vector<std::string> tried;
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  auto get_display = reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
  auto query_devices = reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));

  std::vector<EGLDisplay> candidates;
  if (has_extension(client, "EGL_EXT_platform_device") && get_display && query_devices) {
    EGLDeviceEXT devices[16];
    EGLint count = 0;
    if (query_devices(16, devices, &count) && count > 0) {
      // Graphics cards before software devices (Mesa lists llvmpipe as one).
      auto query_string =
          reinterpret_cast<PFNEGLQUERYDEVICESTRINGEXTPROC>(eglGetProcAddress("eglQueryDeviceStringEXT"));
      std::vector<EGLDeviceEXT> hardware, software;
      for (EGLint i = 0; i < count; ++i) {
        const char* ext = query_string ? query_string(devices[i], EGL_EXTENSIONS) : nullptr;
        (has_extension(ext, "EGL_MESA_device_software") ? software : hardware).push_back(devices[i]);
      }
      for (const auto* group : {&hardware, &software})
        for (EGLDeviceEXT d : *group) candidates.push_back(get_display(EGL_PLATFORM_DEVICE_EXT, d, nullptr));
    } else {
      tried.push_back("device platform: no EGL device");
    }
  } else {
    tried.push_back("device platform: EGL_EXT_platform_device missing");
  }
  if (has_extension(client, "EGL_MESA_platform_surfaceless") && get_display) {
    candidates.push_back(get_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr));
  } else {
    tried.push_back("surfaceless platform: EGL_MESA_platform_surfaceless missing");
  }

  for (EGLDisplay display : candidates) {
    if (display == EGL_NO_DISPLAY) {
      tried.push_back(egl_error("eglGetPlatformDisplayEXT"));
      continue;
    }
    std::string why;
    EGLContext context = make_context(display, why);
    if (context == EGL_NO_CONTEXT) {
      tried.push_back(why);
      continue;
    }
    std::ostringstream d;
    d << "OpenGL " << reinterpret_cast<const char*>(glGetString(GL_VERSION)) << " on "
      << reinterpret_cast<const char*>(glGetString(GL_RENDERER));
    GLint major = 0, minor = 0;
    glGetIntegerv(GL_MAJOR_VERSION, &major);
    glGetIntegerv(GL_MINOR_VERSION, &minor);
    if (major < 4 || (major == 4 && minor < 3)) {
      tried.push_back(d.str() + " is older than 4.3");
      eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
      eglDestroyContext(display, context);
      eglTerminate(display);
      continue;
    }
    const std::string renderer = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
    const bool software =
        renderer.find("llvmpipe") != std::string::npos || renderer.find("softpipe") != std::string::npos;
    return std::unique_ptr<GlContext>(new GlContext(display, context, d.str(), software));
  }
  std::string all = "no headless OpenGL 4.3 context";
  for (const auto& t : tried) all += "; " + t;
  throw GpuError(all);
}

Buffer make_buffer(GLsizeiptr bytes, const void* data, GLenum usage) {
  GLuint id = 0;
  glCreateBuffers(1, &id);
  Buffer b(id);
  glNamedBufferData(id, bytes > 0 ? bytes : 16, data, usage);
  check_gl("creating a buffer");
  return b;
}

Program make_program(std::initializer_list<std::pair<GLenum, const char*>> stages, const char* name) {
  Program program(glCreateProgram());
  std::vector<GLuint> shaders;
  for (const auto& [stage, source] : stages) {
    const GLuint s = glCreateShader(stage);
    glShaderSource(s, 1, &source, nullptr);
    glCompileShader(s);
    GLint ok = 0;
    glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
    if (!ok) {
      char log[4096] = {};
      glGetShaderInfoLog(s, sizeof log, nullptr, log);
      glDeleteShader(s);
      for (GLuint t : shaders) glDeleteShader(t);
      throw GpuError(std::string("compiling ") + name + ": " + log);
    }
    glAttachShader(program.get(), s);
    shaders.push_back(s);
  }
  glLinkProgram(program.get());
  for (GLuint s : shaders) glDeleteShader(s);
  GLint ok = 0;
  glGetProgramiv(program.get(), GL_LINK_STATUS, &ok);
  if (!ok) {
    char log[4096] = {};
    glGetProgramInfoLog(program.get(), sizeof log, nullptr, log);
    throw GpuError(std::string("linking ") + name + ": " + log);
  }
  check_gl(name);
  return program;
}

GLint uniform(const Program& p, const char* name) {
  return glGetUniformLocation(p.get(), name);
}

void set_matrix(const Program& program, const char* name, const glm::dmat4& m) {
  const glm::mat4 f(m);
  glProgramUniformMatrix4fv(program.get(), uniform(program, name), 1, GL_FALSE, glm::value_ptr(f));
}

void aim_depth_program(const Program& depth, const Eigen::Vector3d& eye) {
  const double d = eye.norm();
  if (!(d > 1.0 + 1e-9) || !std::isfinite(d))
    throw std::invalid_argument("a camera or light position lies inside the object's bounding sphere");
  const geometry::LookAt view(eye);
  Eigen::Matrix3d rows;
  rows << view.right.transpose(), view.up.transpose(), view.forward.transpose();
  // The image frames the unit sphere: a half-angle whose tangent is 1 / sqrt(d^2 - 1), over NDC's [-1, 1].
  const double focal = std::sqrt(d * d - 1.0);
  set_matrix(depth, "clip_from_object",
             clip_from_view(focal, focal, 1.0, 1.0, 2, 2, std::max(1e-3, d - 1.001), d + 1.001) *
                 view_from_object(rows, -rows * eye));
}

}  // namespace gonio::gpu
