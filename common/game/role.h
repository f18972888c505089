// The two agents: Alice knows the goal, Bob does not; each moves on its own copy of a
// game's board (Game::Step takes kAlice or kBob). A job trains one of them, or is an
// observer: it reads a frozen Alice and plays untrained reference Bobs beside her.
#pragma once

#include <optional>
#include <string_view>

namespace tells {

enum class Role : int { kAlice = 0, kBob = 1, kObserver = 2 };

// "alice", "bob" or "observer", as jobs, sweeps, results and the database name them.
constexpr std::string_view RoleName(Role r) {
  return r == Role::kAlice ? "alice" : (r == Role::kBob ? "bob" : "observer");
}
constexpr std::optional<Role> ParseRole(std::string_view name) {
  if (name == "alice") return Role::kAlice;
  if (name == "bob") return Role::kBob;
  if (name == "observer") return Role::kObserver;
  return std::nullopt;
}

}  // namespace tells
