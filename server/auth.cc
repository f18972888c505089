#include "server/auth.h"

#include <fstream>
#include <sstream>

#include "common/base/strings.h"

namespace tells {

absl::StatusOr<Auth> Auth::FromFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(Cat(path, ": cannot open auth file"));
  std::stringstream ss;
  ss << in.rdbuf();
  return FromText(ss.str(), path);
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
    AuthRole role;
    if (parts[1] == "worker") {
      role = AuthRole::kWorker;
    } else if (parts[1] == "client") {
      role = AuthRole::kClient;
    } else if (parts[1] == "admin") {
      role = AuthRole::kAdmin;
    } else {
      return absl::InvalidArgumentError(
          Cat(source, ":", line_no, ": unknown role '", parts[1], "' (worker, client or admin)"));
    }
    if (parts[0].size() < 8) {
      return absl::InvalidArgumentError(Cat(source, ":", line_no, ": token shorter than 8 characters"));
    }
    a.tokens_[std::string(parts[0])] = {role, parts.size() == 3 ? std::string(parts[2]) : std::string()};
  }
  if (a.tokens_.empty()) return absl::InvalidArgumentError(Cat(source, ": no tokens"));
  return a;
}

absl::Status Auth::Check(const std::optional<std::string>& token, AuthRole needed) const {
  if (!enabled_) return absl::OkStatus();
  if (!token.has_value() || token->empty()) {
    return absl::UnauthenticatedError("missing token: pass --token or set TELLS_TOKEN");
  }
  auto it = tokens_.find(*token);
  if (it == tokens_.end()) return absl::UnauthenticatedError("unknown token");
  const AuthRole have = it->second.first;
  if ((static_cast<int>(have) & static_cast<int>(needed)) == 0) {
    return absl::PermissionDeniedError(Cat("token has role ", have == AuthRole::kWorker ? "worker" : "client",
                                           "; this call needs role ",
                                           needed == AuthRole::kWorker ? "worker" : "client"));
  }
  return absl::OkStatus();
}

}  // namespace tells
