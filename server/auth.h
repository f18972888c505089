// Tokens and roles (docs/deploy.md, "Tokens and TLS").
//
// Auth file: one token per line, `TOKEN ROLE [NAME]`, ROLE one of worker, client, admin
// (both); blank lines and lines starting with '#' are ignored. Without an auth file
// every call is allowed (the local default, bound to loopback).
#pragma once

#include <map>
#include <optional>
#include <string>

#include "absl/status/statusor.h"

namespace tells {

enum class AuthRole { kWorker = 1, kClient = 2, kAdmin = 3 };

class Auth {
 public:
  Auth() = default;  // allows everything
  static absl::StatusOr<Auth> FromFile(const std::string& path);
  static absl::StatusOr<Auth> FromText(const std::string& text, const std::string& source);

  bool enabled() const { return enabled_; }
  // OK, or UNAUTHENTICATED (no or unknown token) / PERMISSION_DENIED (wrong role).
  absl::Status Check(const std::optional<std::string>& bearer_token, AuthRole needed) const;

 private:
  bool enabled_ = false;
  std::map<std::string, std::pair<AuthRole, std::string>> tokens_;
};

}  // namespace tells
