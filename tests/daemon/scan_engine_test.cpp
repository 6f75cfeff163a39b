// The scan engine against the simulated gantry in process (real Modbus TCP on loopback, the
// virtual camera and lamp), in a temporary state directory.

#include "gonio/daemon/scan_engine.h"

#include <gtest/gtest.h>

namespace gonio::daemon {
namespace {}  // namespace
}  // namespace gonio::daemon
