#pragma once
// Helpers shared by the planner tests.

#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include <gtest/gtest.h>

namespace gonio::test {

inline const std::string kDuck = std::string(GONIO_TEST_DATA_DIR) + "/duck.obj";

// A file under a per-test temporary folder, written with the given contents.
inline std::filesystem::path write_temp(const std::string& name, const std::string& contents) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const auto dir = std::filesystem::temp_directory_path() / "gonio-tests" /
                   (std::string(info->test_suite_name()) + "." + info->name());
  std::filesystem::create_directories(dir);
  const auto path = dir / name;
  std::ofstream(path, std::ios::binary) << contents;
  return path;
}

// What `fn` throws as E (its what()), or "accepted" where it throws nothing.
template <class E, class F>
std::string refusal_of(F&& fn) {
  try {
    fn();
  } catch (const E& e) {
    return e.what();
  }
  return "accepted";
}

// Contains `needle`, with a readable failure.
inline ::testing::AssertionResult Contains(const std::string& haystack, const std::string& needle) {
  if (haystack.find(needle) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "'" << haystack << "' does not contain '" << needle << "'";
}

}  // namespace gonio::test
