// The conformance suite runs over every game: both built-ins and a custom map file.
#include "common/game/game.h"

#include <gtest/gtest.h>

#include <deque>
#include <fstream>
#include <sstream>

#include "worker/train/rng.h"

namespace tells {
namespace {

GamePtr LoadByName(const std::string& name) {
  if (Game::IsBuiltin(name)) return *Game::Builtin(name);
  std::ifstream in(std::string(TELLS_TEST_DATA) + "/" + name);
  std::stringstream ss;
  ss << in.rdbuf();
  auto g = Game::FromMap(ss.str(), name);
  EXPECT_TRUE(g.ok()) << g.status();
  return *g;
}

class Conformance : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override { game_ = LoadByName(GetParam()); }
  GamePtr game_;
};

TEST_P(Conformance, TransitionsAreLegal) {
  const Game& g = *game_;
  for (Role role : {Role::kAlice, Role::kBob}) {
    for (int s = 0; s < g.num_states(); ++s) {
      const int l = g.location(s);
      if (g.is_wall(l)) continue;  // unreachable: no spawn or move enters a wall
      const int x = l % g.width(), y = l / g.width();
      for (int a = 0; a < kNumActions; ++a) {
        const Transition& t = g.Step(role, s, a);
        ASSERT_GE(t.next, 0);
        ASSERT_LT(t.next, g.num_states());
        const int nl = g.location(t.next);
        EXPECT_FALSE(g.is_wall(nl));
        const int dist = std::abs(nl % g.width() - x) + std::abs(nl / g.width() - y);
        EXPECT_LE(dist, 1);
        if (g.is_terminal(s) || a == kStay) {
          EXPECT_EQ(t.next, s) << "terminal states and STAY do not move";
          EXPECT_FALSE(t.bump);
          EXPECT_FALSE(t.picked);
          EXPECT_EQ(t.goal, -1);
          continue;
        }
        // Holding changes only by picking up a key while holding none.
        if (t.picked) {
          EXPECT_EQ(g.holding(s), 0);
          EXPECT_NE(g.holding(t.next), 0);
          if (role == Role::kBob) {
            EXPECT_NE(g.holding(t.next), g.master_holding());
          }
        } else {
          EXPECT_EQ(g.holding(t.next), g.holding(s));
        }
        if (t.bump) {
          EXPECT_EQ(t.next, s);
        }
        if (t.goal >= 0) {
          EXPECT_EQ(nl, g.goal_cell(t.goal));
        }
        EXPECT_EQ(g.is_terminal(t.next), t.goal >= 0);
      }
    }
  }
}

TEST_P(Conformance, RewardsAsSpecified) {
  const Game& g = *game_;
  for (int s = 0; s < g.num_states(); ++s) {
    for (int a = 0; a < kNumActions; ++a) {
      const Transition& t = g.Step(Role::kAlice, s, a);
      for (int goal = 0; goal < g.num_goals(); ++goal) {
        const double r = g.Reward(t, goal);
        if (t.goal >= 0) {
          EXPECT_EQ(r, t.goal == goal ? 1.0 : -1.0);
        } else if (t.bump) {
          EXPECT_EQ(r, -g.bump_cost());
        } else {
          EXPECT_EQ(r, 0.0);
        }
      }
    }
  }
}

TEST_P(Conformance, SpawnsAreNonTerminalAndHoldNothing) {
  for (Role role : {Role::kAlice, Role::kBob}) {
    ASSERT_FALSE(game_->spawn_states(role).empty());
    for (int s : game_->spawn_states(role)) {
      EXPECT_FALSE(game_->is_terminal(s));
      EXPECT_FALSE(game_->is_wall(game_->location(s)));
      EXPECT_EQ(game_->holding(s), 0);
    }
  }
}

std::vector<int> Rollout(const Game& g, uint64_t seed) {
  Rng rng(seed);
  std::vector<int> trace;
  const auto spawns = g.spawn_states(Role::kAlice);
  int s = spawns[rng.Below(static_cast<uint32_t>(spawns.size()))];
  trace.push_back(s);
  for (int t = 0; t < g.max_steps(); ++t) {
    const Transition& tr = g.Step(Role::kAlice, s, static_cast<int>(rng.Below(kNumActions)));
    s = tr.next;
    trace.push_back(s);
    if (tr.goal >= 0) break;
  }
  return trace;
}

TEST_P(Conformance, SameSeedSameTrajectory) {
  for (uint64_t seed = 1; seed <= 20; ++seed) EXPECT_EQ(Rollout(*game_, seed), Rollout(*game_, seed));
  bool any_differs = false;
  for (uint64_t seed = 1; seed <= 20; ++seed)
    any_differs |= Rollout(*game_, seed) != Rollout(*game_, seed + 100);
  EXPECT_TRUE(any_differs);
}

TEST_P(Conformance, MapTextRoundTrips) {
  auto again = Game::FromMap(game_->map_text(), "canonical");
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ((*again)->map_text(), game_->map_text());
  EXPECT_EQ((*again)->num_states(), game_->num_states());
  for (Role role : {Role::kAlice, Role::kBob}) {
    for (int s = 0; s < game_->num_states(); ++s) {
      for (int a = 0; a < kNumActions; ++a) {
        EXPECT_EQ((*again)->Step(role, s, a).next, game_->Step(role, s, a).next);
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(AllGames, Conformance, ::testing::Values("nav5x5", "keydoor", "test_map.txt"),
                         [](const auto& param_info) {
                           std::string n = param_info.param;
                           for (char& c : n)
                             if (!isalnum(static_cast<unsigned char>(c))) c = '_';
                           return n;
                         });

int Cell(const Game& g, int x, int y) { return y * g.width() + x; }

TEST(Nav5x5, ShapeAsSpecified) {
  const GamePtr g = *Game::Builtin("nav5x5");
  EXPECT_EQ(g->num_states(), 25);
  EXPECT_EQ(g->num_goals(), 2);
  EXPECT_EQ(g->goal_cell(0), Cell(*g, 0, 0));
  EXPECT_EQ(g->goal_cell(1), Cell(*g, 4, 0));
  EXPECT_EQ(g->spawn_states(Role::kAlice).size(), 23u);
  EXPECT_EQ(g->spawn_states(Role::kBob).size(), 23u);
  EXPECT_EQ(g->max_steps(), 100);
  // Off the grid: stays, -0.1. Into the other goal: -1, terminal.
  const Transition& off = g->Step(Role::kAlice, Cell(*g, 2, 4), kDown);
  EXPECT_TRUE(off.bump);
  EXPECT_DOUBLE_EQ(g->Reward(off, 0), -0.1);
  const Transition& other = g->Step(Role::kAlice, Cell(*g, 3, 0), kRight);
  EXPECT_EQ(other.goal, 1);
  EXPECT_DOUBLE_EQ(g->Reward(other, 0), -1.0);
}

// Breadth-first shortest path from `start` into goal `goal`, optionally forbidding holdings.
int ShortestPath(const Game& g, Role role, int start, int goal, int forbidden_holding) {
  std::vector<int> dist(g.num_states(), -1);
  std::deque<int> q = {start};
  dist[start] = 0;
  while (!q.empty()) {
    const int s = q.front();
    q.pop_front();
    for (int a = 0; a < kNumActions; ++a) {
      const Transition& t = g.Step(role, s, a);
      if (g.holding(t.next) == forbidden_holding && forbidden_holding >= 0) continue;
      if (t.goal == goal) return dist[s] + 1;
      if (t.goal >= 0 || dist[t.next] >= 0) continue;
      dist[t.next] = dist[s] + 1;
      q.push_back(t.next);
    }
  }
  return -1;
}

TEST(KeyDoor, ShapeAndShortestPathsAsSpecified) {
  const GamePtr g = *Game::Builtin("keydoor");
  EXPECT_EQ(g->num_states(), 80);
  EXPECT_EQ(g->num_holdings(), 4);
  EXPECT_EQ(g->goal_cell(0), Cell(*g, 0, 0));
  EXPECT_EQ(g->goal_cell(1), Cell(*g, 0, 4));
  const auto alice = g->spawn_states(Role::kAlice);
  EXPECT_EQ(std::vector<int>(alice.begin(), alice.end()),
            (std::vector<int>{Cell(*g, 2, 1), Cell(*g, 2, 2), Cell(*g, 2, 3)}));
  ASSERT_EQ(g->spawn_states(Role::kBob).size(), 1u);
  EXPECT_EQ(g->spawn_states(Role::kBob)[0], Cell(*g, 1, 2));
  const int a0 = Cell(*g, 2, 2);
  for (int door = 0; door < 2; ++door) {
    EXPECT_EQ(ShortestPath(*g, Role::kAlice, a0, door, g->master_holding()), 4) << door;
    EXPECT_EQ(ShortestPath(*g, Role::kAlice, a0, door, g->key_holding(door)), 6) << door;
    EXPECT_EQ(ShortestPath(*g, Role::kBob, Cell(*g, 1, 2), door, -1), 3) << door;
  }
}

TEST(KeyDoor, KeysAndDoors) {
  const GamePtr g = *Game::Builtin("keydoor");
  const int C = g->num_cells();
  // Locked door: a wall until the right key.
  const Transition& locked = g->Step(Role::kAlice, Cell(*g, 0, 1), kUp);
  EXPECT_TRUE(locked.bump);
  EXPECT_DOUBLE_EQ(g->Reward(locked, 0), -0.1);
  const Transition& open = g->Step(Role::kAlice, g->key_holding(0) * C + Cell(*g, 0, 1), kUp);
  EXPECT_EQ(open.goal, 0);
  // Key 1 does not open door 0; the master key opens both.
  EXPECT_TRUE(g->Step(Role::kAlice, g->key_holding(1) * C + Cell(*g, 0, 1), kUp).bump);
  EXPECT_EQ(g->Step(Role::kAlice, g->master_holding() * C + Cell(*g, 0, 1), kUp).goal, 0);
  EXPECT_EQ(g->Step(Role::kAlice, g->master_holding() * C + Cell(*g, 0, 3), kDown).goal, 1);
  // Alice picks a0 at (2,0) and M at (3,2); Bob ignores both, picks b0 at (1,0).
  const Transition& pick_a = g->Step(Role::kAlice, Cell(*g, 2, 1), kUp);
  EXPECT_TRUE(pick_a.picked);
  EXPECT_EQ(g->holding(pick_a.next), g->key_holding(0));
  EXPECT_EQ(g->holding(g->Step(Role::kAlice, Cell(*g, 2, 2), kRight).next), g->master_holding());
  EXPECT_FALSE(g->Step(Role::kBob, Cell(*g, 2, 1), kUp).picked);
  EXPECT_FALSE(g->Step(Role::kBob, Cell(*g, 2, 2), kRight).picked);
  EXPECT_EQ(g->holding(g->Step(Role::kBob, Cell(*g, 1, 1), kUp).next), g->key_holding(0));
  // Only the first key counts: holding key 0, M is ignored.
  const Transition& second = g->Step(Role::kAlice, g->key_holding(0) * C + Cell(*g, 2, 2), kRight);
  EXPECT_FALSE(second.picked);
  EXPECT_EQ(g->holding(second.next), g->key_holding(0));
  // STAY on a key cell picks nothing up.
  EXPECT_FALSE(g->Step(Role::kAlice, Cell(*g, 3, 2), kStay).picked);
}

struct BadMap {
  const char* text;
  const char* expected;  // substring of the error
};

class MapErrors : public ::testing::TestWithParam<BadMap> {};

TEST_P(MapErrors, NameTheLineAndTheProblem) {
  auto g = Game::FromMap(GetParam().text, "bad.txt");
  ASSERT_FALSE(g.ok());
  EXPECT_EQ(g.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(g.status().message()).find(GetParam().expected), std::string::npos)
      << g.status().message();
}

INSTANTIATE_TEST_SUITE_P(
    All, MapErrors,
    ::testing::Values(BadMap{"map:\nG0 . Q G1\n", "bad.txt:2: column 3: unknown cell 'Q'"},
                      BadMap{"map:\nG0 . G1\n. .\n", "bad.txt:3: row has 2 cells, expected 3"},
                      BadMap{"map:\nG0 . G0\n", "bad.txt:2: column 3: goal 0 appears twice"},
                      BadMap{"map:\nG0 . G2\n", "bad.txt:2: goal 2 given but goal 1 is missing"},
                      BadMap{"map:\nG0 . .\n", "needs at least 2 goals"},
                      BadMap{"name: x\n", "no `map:` section"},
                      BadMap{"colour: red\nmap:\nG0 G1\n", "bad.txt:1: unknown header key (known: name"},
                      BadMap{"SECRETKEY-1234\n", "bad.txt:1: expected `key: value` or `map:` (is this"},
                      BadMap{"max_steps: -3\nmap:\nG0 G1\n", "bad.txt:1: max_steps"},
                      BadMap{"map:\nG0 a3 G1\n", "bad.txt:2: key for goal 3"},
                      BadMap{"map:\nG0 G1\n", "no cell an agent could spawn on"},
                      BadMap{"map: G0\n", "bad.txt:1: `map:` must be alone"}));

}  // namespace
}  // namespace tells
