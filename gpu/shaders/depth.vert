#version 430
// Linear view depth of the mesh from a position looking at the origin; the image frames the
// unit bounding sphere (the same projection as the CPU's DepthMapVisibility).
layout(location = 0) in vec3 position;
uniform mat4 clip_from_object;  // built with GLM (gpu/src/projection.h)
out float view_depth;

void main() {
  gl_Position = clip_from_object * vec4(position, 1.0);
  view_depth = gl_Position.w;  // the depth along the view axis
}
