#pragma once
// One spdlog logger per module ("gonio.motion", "gonio.engine", ...), all writing to stderr
// through one sink, so a person can raise or lower them together. The lowest module that logs
// owns this, so every module above can use it.

#include <memory>
#include <string>

#include <spdlog/spdlog.h>

namespace gonio::base {

// The module's logger, made on first use. Thread-safe.
std::shared_ptr<spdlog::logger> logger(const std::string& module);
// Sets every gonio logger's level ("trace" ... "off"); throws std::invalid_argument otherwise.
void set_log_level(const std::string& level);

}  // namespace gonio::base
