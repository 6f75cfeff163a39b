#pragma once
// A scan's samples on disk: a header, then one record per view (its index, its sample count,
// the samples as resample.h lays them out), appended as views come, so a refit never reads
// frames again. A record cut short by a crash is dropped on reading and reported; the frames
// it came from are still on disk, to be resampled again.

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "gonio/fit/resample.h"

namespace gonio::fit {

class SampleFileError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct SampleSet {
  std::uint64_t texels = 0;  // of the atlas the samples index
  int channels = 1;
  std::vector<int> views;  // in the order appended
  std::vector<Sample> samples;
  std::vector<std::size_t> view_begin;  // samples of views[k]: [view_begin[k], view_begin[k+1])
  std::string note;                     // what was dropped on reading, for people
  std::span<const Sample> of_view(std::size_t k) const;
};

// Creates the file with its header where it does not exist; appends one view's record and
// flushes it to disk. Throws SampleFileError (an unwritable file, or one made for another atlas
// or channel count).
void append_samples(const std::filesystem::path& file, std::uint64_t texels, int channels, int view,
                    std::span<const Sample> samples);
// Throws SampleFileError naming the file for one that is not a sample file or is corrupt before
// its last record.
SampleSet read_samples(const std::filesystem::path& file);

}  // namespace gonio::fit
