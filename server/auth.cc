#include "server/auth.h"

#include "common/base/files.h"
#include "common/base/secrets.h"
#include "common/base/sha256.h"
#include "common/base/strings.h"

namespace tells {
namespace {

std::string_view RoleName(AuthRole r) {
  switch (r) {
    case AuthRole::kWorker:
      return "worker";
    case AuthRole::kClient:
      return "client";
    case AuthRole::kAdmin:
      return "admin";
  }
  return "?";
}

// Whether a role may make a call that needs `needed`: admin may all a client may.
bool May(AuthRole have, AuthRole needed) {
  return have == needed || (have == AuthRole::kAdmin && needed == AuthRole::kClient);
}

}  // namespace

absl::StatusOr<Auth> Auth::FromFile(const std::string& path) {
  auto text = ReadFile(path, 1 << 20);
  if (!text.ok())
    return absl::NotFoundError(Cat(path, ": cannot read auth file (", text.status().message(), ")"));
  return FromText(*text, path);
}

absl::StatusOr<Auth> Auth::FromText(const std::string& text, const std::string& source) {
  Auth a;
  a.enabled_ = true;
  int line_no = 0;
  for (std::string_view line : Split(text, "\n", false)) {
    ++line_no;
    line = StripWhitespace(line);
    if (line.empty() || line[0] == '#') continue;
    const auto parts = Split(line, " \t", true);
    if (parts.size() < 2 || parts.size() > 3) {
      return absl::InvalidArgumentError(Cat(source, ":", line_no, ": expected `TOKEN ROLE [NAME]`"));
    }
    Caller caller;
    if (parts[1] == "worker") {
      caller.role = AuthRole::kWorker;
    } else if (parts[1] == "client") {
      caller.role = AuthRole::kClient;
    } else if (parts[1] == "admin") {
      caller.role = AuthRole::kAdmin;
    } else {
      return absl::InvalidArgumentError(
          Cat(source, ":", line_no, ": unknown role (worker, client or admin)"));  // the line may be a token
    }
    if (parts[0].size() < 8) {
      return absl::InvalidArgumentError(Cat(source, ":", line_no, ": token shorter than 8 characters"));
    }
    const std::string digest = Sha256Hex(parts[0]);
    caller.name = parts.size() == 3 ? std::string(parts[2]) : Cat("token-", digest.substr(0, 8));
    for (const Entry& e : a.tokens_) {
      if (e.token_sha256 == digest) {
        return absl::InvalidArgumentError(
            Cat(source, ":", line_no, ": this token is given on an earlier line too"));
      }
    }
    a.tokens_.push_back(Entry{digest, std::move(caller)});
  }
  if (a.tokens_.empty()) return absl::InvalidArgumentError(Cat(source, ": no tokens"));
  return a;
}

absl::StatusOr<Caller> Auth::Check(const std::optional<std::string>& token, AuthRole needed) const {
  if (!enabled_) return Caller{};
  if (!token.has_value() || token->empty()) {
    return absl::UnauthenticatedError(
        needed == AuthRole::kWorker ? "missing token: give tells-worker --auth-file FILE or set TELLS_TOKEN"
                                    : "missing token: pass --token or set TELLS_TOKEN");
  }
  // Hashes are compared, each in full: the time taken says nothing of how close a guess was.
  const std::string digest = Sha256Hex(*token);
  const Entry* found = nullptr;
  for (const Entry& e : tokens_) {
    if (EqualInConstantTime(e.token_sha256, digest)) found = &e;
  }
  if (found == nullptr) return absl::UnauthenticatedError("unknown token");
  if (!May(found->caller.role, needed)) {
    return absl::PermissionDeniedError(
        Cat("token has role ", RoleName(found->caller.role), "; this call needs role ", RoleName(needed)));
  }
  return found->caller;
}

}  // namespace tells
