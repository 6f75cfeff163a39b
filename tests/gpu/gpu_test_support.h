#pragma once
// GPU tests skip, not fail, where no GL context can be made.

#include <gtest/gtest.h>

#include "gonio/gpu/context.h"

#define SKIP_WITHOUT_GPU()                           \
  do {                                               \
    try {                                            \
      gonio::gpu::GlContext::create();               \
    } catch (const gonio::gpu::GpuError& e) {        \
      GTEST_SKIP() << "no GL context: " << e.what(); \
    }                                                \
  } while (0)
