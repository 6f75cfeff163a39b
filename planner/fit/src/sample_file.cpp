#include "gonio/fit/sample_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>

namespace gonio::fit {

namespace {
constexpr char kMagic[8] = {'G', 'O', 'N', 'S', 'M', 'P', 'L', '1'};
struct Header {
  char magic[8];
  std::uint64_t texels;
  std::uint32_t channels, sample_bytes;
};
struct Record {
  std::uint32_t view, count;
};
static_assert(sizeof(Header) == 24 && sizeof(Record) == 8);

[[noreturn]] void fail(const std::filesystem::path& f, const std::string& what) {
  throw SampleFileError("sample file " + f.string() + ": " + what);
}

void write_all(int fd, const void* data, std::size_t n, const std::filesystem::path& f) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) fail(f, std::string("cannot write: ") + std::strerror(errno));
    p += w;
    n -= static_cast<std::size_t>(w);
  }
}
}  // namespace

std::span<const Sample> SampleSet::of_view(std::size_t k) const {
  return std::span<const Sample>(samples).subspan(view_begin[k], view_begin[k + 1] - view_begin[k]);
}

void append_samples(const std::filesystem::path& file, std::uint64_t texels, int channels, int view,
                    std::span<const Sample> samples) {
  if (channels != 1 && channels != 3) fail(file, "samples have 1 or 3 channels");
  std::error_code ec;
  const bool exists = std::filesystem::exists(file, ec);
  if (exists) {
    const SampleSet have = read_samples(file);
    if (have.texels != texels || have.channels != channels)
      fail(file, "made for " + std::to_string(have.texels) + " texels and " + std::to_string(have.channels) +
                     " channels, not " + std::to_string(texels) + " and " + std::to_string(channels));
    if (!have.note.empty()) {
      // Cut the torn tail away before appending, so the record lands on a clean boundary.
      std::uintmax_t good = sizeof(Header);
      for (std::size_t k = 0; k < have.views.size(); ++k)
        good += sizeof(Record) + have.of_view(k).size() * sizeof(Sample);
      std::filesystem::resize_file(file, good, ec);
      if (ec) fail(file, "cannot cut its torn last record: " + ec.message());
    }
  }
  const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) fail(file, std::string("cannot open: ") + std::strerror(errno));
  try {
    if (!exists) {
      Header h{};
      std::memcpy(h.magic, kMagic, sizeof kMagic);
      h.texels = texels;
      h.channels = static_cast<std::uint32_t>(channels);
      h.sample_bytes = sizeof(Sample);
      write_all(fd, &h, sizeof h, file);
    }
    const Record r{static_cast<std::uint32_t>(view), static_cast<std::uint32_t>(samples.size())};
    write_all(fd, &r, sizeof r, file);
    write_all(fd, samples.data(), samples.size_bytes(), file);
    if (::fsync(fd) != 0) fail(file, std::string("cannot flush: ") + std::strerror(errno));
  } catch (...) {
    ::close(fd);
    throw;
  }
  ::close(fd);
}

SampleSet read_samples(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) fail(file, "cannot be read");
  in.seekg(0, std::ios::end);
  const auto size = static_cast<std::uint64_t>(in.tellg());
  in.seekg(0);
  Header h{};
  if (size < sizeof h || !in.read(reinterpret_cast<char*>(&h), sizeof h) ||
      std::memcmp(h.magic, kMagic, sizeof kMagic) != 0)
    fail(file, "is not a gonio sample file");
  if (h.sample_bytes != sizeof(Sample))
    fail(file, "holds samples of " + std::to_string(h.sample_bytes) + " bytes, not " + std::to_string(sizeof(Sample)));
  if (h.channels != 1 && h.channels != 3) fail(file, "names " + std::to_string(h.channels) + " channels");
  SampleSet set;
  set.texels = h.texels;
  set.channels = static_cast<int>(h.channels);
  set.view_begin.push_back(0);
  std::uint64_t at = sizeof h;
  while (at < size) {
    Record r{};
    if (size - at < sizeof r) {
      set.note = "a torn record header at byte " + std::to_string(at) + " was dropped";
      break;
    }
    in.read(reinterpret_cast<char*>(&r), sizeof r);
    const std::uint64_t bytes = std::uint64_t{r.count} * sizeof(Sample);
    if (size - at - sizeof r < bytes) {
      set.note = "view " + std::to_string(r.view) + "'s record is cut short and was dropped";
      break;
    }
    const std::size_t first = set.samples.size();
    set.samples.resize(first + r.count);
    in.read(reinterpret_cast<char*>(set.samples.data() + first), static_cast<std::streamsize>(bytes));
    if (!in) fail(file, "cannot be read at byte " + std::to_string(at));
    for (std::size_t k = first; k < set.samples.size(); ++k) {
      const Sample& s = set.samples[k];
      bool finite = std::isfinite(s.weight);
      for (int c = 0; c < 3; ++c)
        finite = finite && std::isfinite(s.wi[c]) && std::isfinite(s.wo[c]) && std::isfinite(s.value[c]);
      if (s.texel >= h.texels || !finite)
        fail(file,
             "view " + std::to_string(r.view) + " holds a sample of texel " + std::to_string(s.texel) +
                 (s.texel >= h.texels ? " beyond the atlas's " + std::to_string(h.texels) : " that is not finite"));
    }
    set.views.push_back(static_cast<int>(r.view));
    set.view_begin.push_back(set.samples.size());
    at += sizeof r + bytes;
  }
  return set;
}

}  // namespace gonio::fit
