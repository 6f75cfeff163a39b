#pragma once
// The daemon's modules log through the drivers' per-module loggers.

#include "gonio/drivers/log.h"

namespace gonio::daemon {
using drivers::logger;
using drivers::set_log_level;
}  // namespace gonio::daemon
