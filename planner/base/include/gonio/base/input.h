#pragma once
// Strict reading of what people and lab software hand to gonio: numbers on a command line, JSON
// files of views. Every refusal says which input, where in it, and what is wrong.

#include <functional>
#include <initializer_list>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace gonio::base {

// One finite decimal number, all of `text` (an optional sign, no spaces, no hexadecimal, nothing
// after it); throws std::invalid_argument naming `what`, the text and what is wrong with it.
double parse_number(const std::string& text, const std::string& what);

// "a,b,c" -> numbers, each as parse_number reads it; throws naming `what` and the bad item.
std::vector<double> parse_numbers(const std::string& text, const std::string& what);

// `v` scaled to unit length, by its largest magnitude first so that neither 1e200 nor 1e-320
// overflows or underflows; throws naming `what` where v is zero or not finite.
Eigen::Vector3d unit_direction(const Eigen::Vector3d& v, const std::string& what);

// Three finite numbers; throws naming `where`.
Eigen::Vector3d read_vec(const nlohmann::json& j, const std::string& where);

// The keys and array indices (from 0) that lead to a value of a JSON document.
using JsonPath = std::vector<std::string>;

// Reads a JSON file. A number beyond a double's range is refused naming the file and, in the
// words of `describe`, where in it the number stands. parse_json: the same for the text of a
// file named `source` (std::invalid_argument naming it).
nlohmann::json read_json_file(const std::string& path, const std::function<std::string(const JsonPath&)>& describe);
nlohmann::json parse_json(const std::string& text, const std::string& source,
                          const std::function<std::string(const JsonPath&)>& describe);

// The "views" array of a views file ({"views": [...]}), one object per view with `keys` in each;
// parse_views: of the text of a file named `source`.
nlohmann::json read_views_file(const std::string& path, std::initializer_list<const char*> keys);
nlohmann::json parse_views(const std::string& text, const std::string& source, std::initializer_list<const char*> keys);

void write_json_file(const std::string& path, const nlohmann::json& j);

}  // namespace gonio::base
