#pragma once
// The error every module throws for a configuration it cannot use (a rig file, goniod's own, a
// scan spec), and how a message quotes what a person typed.

#include <stdexcept>
#include <string>
#include <string_view>

namespace gonio::base {

// A configuration that cannot be used; what() names the file, line and key.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// What is wrong with one option of a set: its key (as a file or a request names it) and why.
struct Problem {
  std::string key, message;
};

// `text` as a message may quote it: control bytes written out (\0, \n, \x1b, ...), so that
// none cuts a message short or reaches a terminal raw.
std::string visible(std::string_view text);

}  // namespace gonio::base
