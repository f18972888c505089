// The two agents: Alice knows the goal, Bob does not. A job trains one of them, and each
// moves on its own copy of a game's board.
#pragma once

#include <optional>
#include <string_view>

namespace tells {

enum class Role : int { kAlice = 0, kBob = 1 };

// "alice" or "bob", as jobs, sweeps, results and the database name them.
constexpr std::string_view RoleName(Role r) { return r == Role::kAlice ? "alice" : "bob"; }
constexpr std::optional<Role> ParseRole(std::string_view name) {
  if (name == "alice") return Role::kAlice;
  if (name == "bob") return Role::kBob;
  return std::nullopt;
}

}  // namespace tells
