
# Shaders stay in their own files; the build embeds them as string constants.
set(GONIO_SHADERS depth.vert depth.frag reach.comp gain.comp reduce.comp render.vert render.frag)
set(shader_header ${CMAKE_CURRENT_BINARY_DIR}/generated/gonio_shaders.h)
set(shader_paths)
foreach(s ${GONIO_SHADERS})
  list(APPEND shader_paths ${CMAKE_CURRENT_SOURCE_DIR}/shaders/${s})
endforeach()
gonio_embed_files(HEADER ${shader_header} NAMESPACE gonio::gpu::shaders FILES ${shader_paths}
                  COMMENT "Embedding GPU shaders")

gonio_add_module(NAME gpu
  SOURCES src/context.cpp src/gpu_evaluator.cpp src/renderer.cpp ${shader_header}
  PUBLIC gonio::planner
  PRIVATE OpenGL::OpenGL OpenGL::EGL glm::glm)
target_include_directories(gonio_gpu PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
