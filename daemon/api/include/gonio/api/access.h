#pragma once
// Who may call what over TCP: named tokens, each with a role, from a tokens file; a call needs
// its route's role or a higher one (docs/api.md, "Roles"). The Unix socket is guarded by its
// file mode and group instead: whoever can open it may do everything.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace gonio::api {

// Ordered: each may do what the ones before it may.
enum class Role {
  observer,   // every GET, the event stream, and the e-stop
  operator_,  // scans and the rig
  admin,      // deleting scans and their data, reading the audit
};
const char* to_string(Role r);  // "observer", "operator", "admin"
std::optional<Role> role_named(const std::string& name);

struct ApiToken {
  std::string name;  // who bears it, in the audit
  Role role = Role::operator_;
  std::string secret;  // at least 32 characters
};

// The tokens file: TOML, readable by nobody else (check_secret_file), one [[token]] table per token:
//   [[token]]
//   name = "alice"
//   role = "operator"
//   secret = "…"        # at least 32 characters, no spaces
// Names and secrets unique. Throws ApiError naming the file, line and key.
std::vector<ApiToken> load_tokens(const std::filesystem::path& file);

// Refuses a file that holds a secret (a tokens file, a TLS key) where others may read it: no
// permission for others, and for its group only where that is goniod's own group (0640 root:gonio
// under systemd). `what` names it in the message. Throws ApiError.
void check_secret_file(const std::filesystem::path& file, const std::string& what);

// The single-token file (load_or_create_token in server.h) as one operator token.
ApiToken legacy_token(std::string secret);

// The token `secret` is, compared in time independent of where it differs; nullptr where none.
const ApiToken* find_token(const std::vector<ApiToken>& tokens, const std::string& secret);

}  // namespace gonio::api
