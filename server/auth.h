// Tokens and roles (docs/security.md).
//
// Auth file: one token per line, `TOKEN ROLE [NAME]`, ROLE one of worker, client, admin;
// blank lines and lines starting with '#' are ignored. A token given twice is refused.
// NAME says who holds the token: the sweeps it submits are that name's, and the log
// names it with every submit, cancel and export (without a NAME, a name is made from
// the token's hash). Without an auth file every call is allowed (the local default,
// bound to loopback) and every caller is an admin with no name.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace tells {

// What a call needs. worker: the worker service. client: reading everything, submitting,
// and cancelling one's own sweeps. admin: what client may, and cancelling anyone's
// sweep, exporting the database, clearing a quarantined worker.
enum class AuthRole { kWorker = 1, kClient = 2, kAdmin = 4 };

struct Caller {
  AuthRole role = AuthRole::kAdmin;
  std::string name;
  bool admin() const { return role == AuthRole::kAdmin; }
};

class Auth {
 public:
  Auth() = default;  // allows everything
  static absl::StatusOr<Auth> FromFile(const std::string& path);
  static absl::StatusOr<Auth> FromText(const std::string& text, const std::string& source);

  bool enabled() const { return enabled_; }
  // The caller a token names if its role may make a call that needs `needed`; otherwise
  // UNAUTHENTICATED (no or unknown token) or PERMISSION_DENIED (a role that may not). The
  // token is compared with every known one in time that does not depend on where they
  // differ.
  absl::StatusOr<Caller> Check(const std::optional<std::string>& bearer_token, AuthRole needed) const;

 private:
  struct Entry {
    std::string token_sha256;
    Caller caller;
  };
  bool enabled_ = false;
  std::vector<Entry> tokens_;
};

}  // namespace tells
