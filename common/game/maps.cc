// The paper's two games as built-in maps (docs/model.md, "Games").
#include "common/base/strings.h"
#include "common/game/game.h"

namespace tells {
namespace {

constexpr std::string_view kNav5x5 =
    R"(# Strouse et al. 2018, spatial navigation: two goals in the top corners.
name: nav5x5
max_steps: 100
bump_cost: 0.1
map:
G0 .  .  .  G1
.  .  .  .  .
.  .  .  .  .
.  .  .  .  .
.  .  .  .  .
)";

constexpr std::string_view kKeyDoor =
    R"(# Strouse et al. 2018, key and door: doors need a key; Alice also has a master key M.
name: keydoor
max_steps: 100
bump_cost: 0.1
map:
D0 b0 a0 .
.  .  A  .
.  B  A  M
.  .  A  .
D1 b1 a1 .
)";

}  // namespace

bool Game::IsBuiltin(std::string_view name) { return name == "nav5x5" || name == "keydoor"; }

std::string_view Game::BuiltinMap(std::string_view name) { return name == "nav5x5" ? kNav5x5 : kKeyDoor; }

absl::StatusOr<GamePtr> Game::Builtin(std::string_view name) {
  if (!IsBuiltin(name)) {
    return absl::InvalidArgumentError(
        Cat("unknown game '", name, "' (built-in: nav5x5, keydoor; or a path to a map file)"));
  }
  // Built once: a Game is immutable, and every job and every submitted sweep asks for one.
  static const absl::StatusOr<GamePtr> nav = FromMap(kNav5x5, "<builtin nav5x5>");
  static const absl::StatusOr<GamePtr> keydoor = FromMap(kKeyDoor, "<builtin keydoor>");
  return name == "nav5x5" ? nav : keydoor;
}

}  // namespace tells
