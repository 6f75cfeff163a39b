#include "gonio/base/log.h"

#include <mutex>

#include <spdlog/sinks/stdout_sinks.h>

namespace gonio::base {

namespace {
std::mutex g_mutex;
spdlog::level::level_enum g_level = spdlog::level::info;
}  // namespace

std::shared_ptr<spdlog::logger> logger(const std::string& module) {
  std::lock_guard lock(g_mutex);
  const std::string name = "gonio." + module;
  if (auto l = spdlog::get(name)) return l;
  static auto sink = std::make_shared<spdlog::sinks::stderr_sink_mt>();
  auto l = std::make_shared<spdlog::logger>(name, sink);
  l->set_level(g_level);
  l->set_pattern("%Y-%m-%d %H:%M:%S.%e %n %l: %v");
  spdlog::register_logger(l);
  return l;
}

void set_log_level(const std::string& level) {
  const auto l = spdlog::level::from_str(level);
  if (l == spdlog::level::off && level != "off")
    throw std::invalid_argument("the log level must be trace, debug, info, warn, error, critical or off, not '" +
                                level + "'");
  std::lock_guard lock(g_mutex);
  g_level = l;
  spdlog::apply_all([&](const std::shared_ptr<spdlog::logger>& lg) {
    if (lg->name().rfind("gonio.", 0) == 0) lg->set_level(l);
  });
}

}  // namespace gonio::base
