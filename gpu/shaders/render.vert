#version 430
// A pinhole camera (OpenCV convention: x right, y down, z forward) viewing the object.
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec2 atlas_uv;
uniform mat4 clip_from_object;  // built with GLM (gpu/src/projection.h)
out vec3 object_position;
out vec3 object_normal;
out vec2 uv;

void main() {
  object_position = position;
  object_normal = normal;
  uv = atlas_uv;
  gl_Position = clip_from_object * vec4(position, 1.0);
}
