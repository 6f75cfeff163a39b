#pragma once
// A fresh directory for one test, removed afterwards: <tmp>/<prefix>-<pid>-<serial>. Keep the
// prefix short where a Unix socket goes inside (their paths hold at most 107 bytes).

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <string>
#include <string_view>
#include <system_error>

namespace gonio::test {

struct TempDir {
  std::filesystem::path path;
  explicit TempDir(std::string_view prefix) {
    static std::atomic<int> serial{0};
    path = std::filesystem::temp_directory_path() /
           (std::string(prefix) + "-" + std::to_string(::getpid()) + "-" + std::to_string(serial++));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
};

}  // namespace gonio::test
