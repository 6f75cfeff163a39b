#pragma once
// Whether this machine can make a GL context (Mesa's llvmpipe, or a GPU's driver): the tests
// that render skip, saying so, where it cannot.

#include "gonio/gpu/context.h"

namespace gonio::test {

inline bool have_gl() {
  try {
    gpu::GlContext::create();
    return true;
  } catch (const gpu::GpuError&) {
    return false;
  }
}

}  // namespace gonio::test
