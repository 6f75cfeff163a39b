#include "gonio/api/access.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <set>

#include "gonio/api/server.h"
// GCC 12 warns falsely (its bug 105329) on std::string's operator+ as inlined here from Table.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wrestrict"
#include "gonio/base/config_table.h"
#pragma GCC diagnostic pop

namespace gonio::api {

namespace fs = std::filesystem;

const char* to_string(Role r) {
  switch (r) {
    case Role::observer:
      return "observer";
    case Role::operator_:
      return "operator";
    case Role::admin:
      return "admin";
  }
  return "?";
}

std::optional<Role> role_named(const std::string& name) {
  for (Role r : {Role::observer, Role::operator_, Role::admin})
    if (name == to_string(r)) return r;
  return std::nullopt;
}

void check_secret_file(const fs::path& file, const std::string& what) {
  const std::string named = what + " '" + file.string() + "'";
  struct stat st {};
  if (::stat(file.c_str(), &st) != 0)
    throw ApiError(std::string("cannot read ").append(named).append(": ") + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) throw ApiError(named + " is not a file");
  if ((st.st_mode & 007) || ((st.st_mode & 070) && st.st_gid != ::getegid()))
    throw ApiError(named + " may be read by others: chmod 600 it (or 640 with goniod's own group)");
}

std::vector<ApiToken> load_tokens(const fs::path& file) {
  check_secret_file(file, "the API tokens file");
  std::vector<ApiToken> out;
  try {
    const std::string name = file.string();
    const toml::table doc = base::config::parse(base::config::read_file(file, "API tokens file"), name);
    base::config::Table top(doc, "", name);
    const toml::node* list = top.find("token");
    if (!list || !list->is_array_of_tables())
      top.fail(list, "token", "must be one [[token]] table per token (name, role, secret)");
    std::set<std::string> names, secrets;
    int i = 0;
    for (const auto& node : *list->as_array()) {
      base::config::Table t(*node.as_table(), "token[" + std::to_string(i++) + "]", name);
      ApiToken token;
      token.name = t.text("name", "", true);
      if (token.name.empty() || token.name.size() > 64 || token.name.find_first_of(" \t") != std::string::npos)
        t.fail(t.find("name"), "name", "'" + token.name + "' must be 1 to 64 characters without spaces");
      if (!names.insert(token.name).second) t.fail(t.find("name"), "name", "'" + token.name + "' is given twice");
      const std::string role = t.text("role", "", true);
      const auto r = role_named(role);
      if (!r) t.fail(t.find("role"), "role", "'" + role + "' is not observer, operator or admin");
      token.role = *r;
      token.secret = t.text("secret", "", true);
      if (token.secret.size() < 32 || token.secret.find_first_of(" \t") != std::string::npos)
        t.fail(t.find("secret"), "secret", "must be at least 32 characters without spaces");
      if (!secrets.insert(token.secret).second)
        t.fail(t.find("secret"), "secret", "is also another token's: each token's secret must be its own");
      t.no_unknown_keys();
      out.push_back(std::move(token));
    }
    top.no_unknown_keys();
  } catch (const base::ConfigError& e) {
    throw ApiError(e.what());
  }
  return out;
}

ApiToken legacy_token(std::string secret) {
  return {"api-token", Role::operator_, std::move(secret)};
}

const ApiToken* find_token(const std::vector<ApiToken>& tokens, const std::string& secret) {
  const ApiToken* found = nullptr;
  for (const auto& t : tokens) {     // every token compared, whichever matches: the time tells nothing
    if (t.secret.empty()) continue;  // no secret: no token (and no modulus below)
    unsigned char diff = t.secret.size() == secret.size() ? 0 : 1;
    for (std::size_t i = 0; i < secret.size(); ++i)
      diff |= static_cast<unsigned char>(t.secret[i % t.secret.size()] ^ secret[i]);
    if (diff == 0 && !secret.empty()) found = &t;
  }
  return found;
}

}  // namespace gonio::api
