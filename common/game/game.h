// Games are data: an ASCII map plus a small legend, parsed into an immutable Game.
//
// The two games of the paper are built in (see maps.cc):
//
//   nav5x5                      keydoor (each agent on its own copy)
//   G0 .  .  .  G1               D0 b0 a0 .
//   .  .  .  .  .                .  .  A  .
//   .  .  .  .  .                .  B  A  M
//   .  .  .  .  .                .  .  A  .
//   .  .  .  .  .                D1 b1 a1 .
//
// Optimal returns: nav5x5 +1 for both agents (walk to the goal, never bump);
// keydoor +1, Alice in 4 steps from (2,2) via her own key (6 via M), Bob in 3.
//
// Map file format (what `game: path/to/map.txt` reads):
//   # comment                 lines starting with '#' are ignored, as are blank lines
//   name: mygame              optional header lines `key: value` (name, max_steps, bump_cost)
//   map:                      then one line per row, cells separated by spaces
//   G0 . X G1
// Cells: `.` floor, `X` wall, `Gk` goal k (always open), `Dk` door for goal k (locked
// unless the agent holds key k or the master key), `ak`/`bk` Alice's/Bob's key for door k,
// `M` master key (Alice only), `A`/`B` Alice's/Bob's spawn cell, `S` both agents' spawn.
// Goals are numbered 0..K-1 (2 <= K <= 8). An agent with no spawn cell of its own spawns
// uniformly on every cell that is neither wall nor goal.
//
// Rules (docs/model.md): moving off the grid, into a wall or into a locked door leaves the agent
// in place and costs `bump_cost`; entering the episode's goal gives +1, another goal -1,
// both terminal; STAY costs nothing and picks nothing up; an agent holding no key picks up
// the first of its own keys whose cell it moves onto. State = holding x location, where
// holding is none, then master (if the map has M), then key k for each goal (if the map
// has any key). Location index l = y * width + x, y = 0 the top row.
//
// Thread-safety: a Game is immutable after construction; share it freely.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "common/game/role.h"

namespace tells {

inline constexpr int kNumActions = 5;
inline constexpr int kMaxGoals = 8;
enum Action : int { kUp = 0, kRight = 1, kDown = 2, kLeft = 3, kStay = 4 };
inline constexpr std::array<const char*, kNumActions> kActionNames = {"up", "right", "down", "left", "stay"};

// The outcome of one action in one state for one role. Games are deterministic.
struct Transition {
  int32_t next = 0;     // next state index
  int8_t goal = -1;     // goal entered (terminal), or -1
  bool bump = false;    // moved into the edge, a wall or a locked door
  bool picked = false;  // picked up a key this step (next state's holding says which)
};

class Game;
using GamePtr = std::shared_ptr<const Game>;

class Game {
 public:
  // Parses a map. `source` names the text in error messages ("file.txt:LINE: problem").
  static absl::StatusOr<GamePtr> FromMap(std::string_view text, std::string_view source);
  // "nav5x5" or "keydoor".
  static absl::StatusOr<GamePtr> Builtin(std::string_view name);
  static bool IsBuiltin(std::string_view name);
  // The built-in map text, for `name` in {nav5x5, keydoor}. REQUIRES: IsBuiltin(name).
  static std::string_view BuiltinMap(std::string_view name);

  const std::string& name() const { return name_; }
  int width() const { return width_; }
  int height() const { return height_; }
  int num_cells() const { return width_ * height_; }
  int num_goals() const { return static_cast<int>(goal_cells_.size()); }
  int num_holdings() const { return num_holdings_; }
  int num_states() const { return num_holdings_ * num_cells(); }
  int max_steps() const { return max_steps_; }
  double bump_cost() const { return bump_cost_; }
  bool has_keys() const { return num_holdings_ > 1; }

  int goal_cell(int goal) const { return goal_cells_[goal]; }
  // Goal index of a cell, or -1.
  int goal_at(int cell) const { return goal_of_cell_[cell]; }
  bool is_wall(int cell) const { return wall_[cell] != 0; }
  bool is_door(int goal) const { return door_[goal] != 0; }
  int location(int state) const { return state % num_cells(); }
  int holding(int state) const { return state / num_cells(); }
  bool is_terminal(int state) const { return goal_of_cell_[location(state)] >= 0; }
  // Holding index of the master key, or -1 if the map has none.
  int master_holding() const { return master_holding_; }
  // Holding index of key k, or -1 if the map has no keys.
  int key_holding(int goal) const { return has_key_holdings_ ? first_key_holding_ + goal : -1; }

  const Transition& Step(Role role, int state, int action) const {
    return table_[(static_cast<int>(role) * num_states() + state) * kNumActions + action];
  }
  // Reward of a transition when the episode's goal is `goal`.
  double Reward(const Transition& t, int goal) const {
    if (t.goal >= 0) return t.goal == goal ? 1.0 : -1.0;
    return t.bump ? -bump_cost_ : 0.0;
  }
  // States an agent spawns in, uniformly; all have holding none.
  std::span<const int> spawn_states(Role role) const { return spawns_[static_cast<int>(role)]; }
  // The map in canonical form (what FromMap parsed), for embedding into jobs.
  const std::string& map_text() const { return map_text_; }

 private:
  friend class MapReader;  // FromMap's parts (game.cc)
  Game() = default;
  void BuildTables();

  std::string name_;
  std::string map_text_;
  int width_ = 0;
  int height_ = 0;
  int max_steps_ = 100;
  double bump_cost_ = 0.1;
  int num_holdings_ = 1;
  int master_holding_ = -1;
  bool has_key_holdings_ = false;
  int first_key_holding_ = -1;
  std::vector<int> goal_cells_;
  std::vector<int8_t> door_;       // per goal
  std::vector<int> goal_of_cell_;  // per cell
  std::vector<uint8_t> wall_;      // per cell
  std::vector<int8_t> alice_key_;  // per cell: goal of Alice's key there, or -1
  std::vector<int8_t> bob_key_;    // per cell: goal of Bob's key there, or -1
  std::vector<uint8_t> master_;    // per cell
  std::array<std::vector<int>, 2> spawns_;
  std::vector<Transition> table_;  // [role][state][action]
};

}  // namespace tells
