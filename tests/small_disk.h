#pragma once
// A full disk for tests, on real file systems: a state directory on a small tmpfs (the journal)
// with a roomy one on its scans/ folder (the frames), so that filling the first fails every
// journal write and no frame file. Mounting needs CAP_SYS_ADMIN (CI runs as root); without it
// the tests that need it skip, saying why.

#include <fcntl.h>
#include <sys/mount.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "temp_dir.h"

namespace gonio::test {

namespace fs = std::filesystem;

// A tmpfs of `size` on `at` (made) for its scope. Needs CAP_SYS_ADMIN (CI runs as root).
struct Tmpfs {
  fs::path at;
  bool mounted = false;
  std::string why;
  Tmpfs(fs::path p, const std::string& size) : at(std::move(p)) {
    fs::create_directories(at);
    mounted = ::mount("tmpfs", at.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, ("size=" + size).c_str()) == 0;
    if (!mounted) why = std::string("cannot mount a tmpfs to fill: ") + std::strerror(errno);
  }
  ~Tmpfs() {
    if (mounted) ::umount2(at.c_str(), MNT_DETACH);
  }
  Tmpfs(const Tmpfs&) = delete;
  Tmpfs& operator=(const Tmpfs&) = delete;
};

// The journal's file system (state/), small, under a roomy one for the frames (state/scans/).
struct SmallJournalDisk {
  TempDir root{"gonio-disk"};
  Tmpfs state{root.path / "state", "8m"};
  std::optional<Tmpfs> scans;
  SmallJournalDisk() {
    if (state.mounted) scans.emplace(state.at / "scans", "512m");
  }
  bool ok() const { return state.mounted && scans && scans->mounted; }
  std::string why() const { return state.mounted ? scans->why : state.why; }

  // Writes a file until the journal's file system has no byte left.
  void fill() {
    const int fd = ::open(ballast().c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    ASSERT_GE(fd, 0) << std::strerror(errno);
    std::vector<char> chunk(1 << 20, 'x');
    for (std::size_t n = chunk.size(); n >= 512; n /= 2)
      while (::write(fd, chunk.data(), n) == static_cast<ssize_t>(n)) {
      }
    EXPECT_EQ(errno, ENOSPC);
    ::close(fd);
  }
  void free() { fs::remove(ballast()); }
  fs::path ballast() const { return state.at / "ballast"; }
};

}  // namespace gonio::test

#define REQUIRE_SMALL_DISK(d)                 \
  do {                                        \
    if (!(d).ok()) GTEST_SKIP() << (d).why(); \
  } while (0)
