#include "common/game/game.h"
#include "common/base/strings.h"

#include <charconv>
#include <cmath>
#include <sstream>

namespace tells {
namespace {

constexpr int kMaxSide = 32;

struct Cell {
  enum Kind { kFloor, kWall, kGoal, kDoor, kAliceKey, kBobKey, kMaster, kSpawnA, kSpawnB, kSpawnBoth };
  Kind kind = kFloor;
  int index = -1;  // goal index for goals, doors and keys
};

// Parses one cell token; returns false for an unknown token.
bool ParseCell(std::string_view tok, Cell* cell) {
  if (tok == ".") return *cell = {Cell::kFloor, -1}, true;
  if (tok == "X") return *cell = {Cell::kWall, -1}, true;
  if (tok == "M") return *cell = {Cell::kMaster, -1}, true;
  if (tok == "A") return *cell = {Cell::kSpawnA, -1}, true;
  if (tok == "B") return *cell = {Cell::kSpawnB, -1}, true;
  if (tok == "S") return *cell = {Cell::kSpawnBoth, -1}, true;
  if (tok.size() < 2) return false;
  Cell::Kind kind;
  switch (tok[0]) {
    case 'G':
      kind = Cell::kGoal;
      break;
    case 'D':
      kind = Cell::kDoor;
      break;
    case 'a':
      kind = Cell::kAliceKey;
      break;
    case 'b':
      kind = Cell::kBobKey;
      break;
    default:
      return false;
  }
  int index = -1;
  auto digits = tok.substr(1);
  auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), index);
  if (ec != std::errc() || end != digits.data() + digits.size() || index < 0) return false;
  *cell = {kind, index};
  return true;
}

std::string CellToken(const Cell& c) {
  switch (c.kind) {
    case Cell::kFloor:
      return ".";
    case Cell::kWall:
      return "X";
    case Cell::kMaster:
      return "M";
    case Cell::kSpawnA:
      return "A";
    case Cell::kSpawnB:
      return "B";
    case Cell::kSpawnBoth:
      return "S";
    case Cell::kGoal:
      return Cat("G", c.index);
    case Cell::kDoor:
      return Cat("D", c.index);
    case Cell::kAliceKey:
      return Cat("a", c.index);
    case Cell::kBobKey:
      return Cat("b", c.index);
  }
  return "?";
}

constexpr int kDx[kNumActions] = {0, 1, 0, -1, 0};
constexpr int kDy[kNumActions] = {-1, 0, 1, 0, 0};

}  // namespace

absl::StatusOr<GamePtr> Game::FromMap(std::string_view text, std::string_view source) {
  auto fail = [&](int line, std::string_view what) {
    return absl::InvalidArgumentError(Cat(source, ":", line, ": ", what));
  };
  std::shared_ptr<Game> g(new Game());
  g->name_ = "custom";
  std::vector<std::vector<Cell>> rows;
  std::vector<int> row_lines;
  bool in_map = false;
  int line_no = 0;
  int map_line = 0;
  for (std::string_view raw : Split(text, "\n", false)) {
    ++line_no;
    std::string_view line = StripWhitespace(raw);
    if (line.empty() || line[0] == '#') continue;
    if (!in_map) {
      auto colon = line.find(':');
      if (colon == std::string_view::npos) {
        return fail(line_no, Cat("expected `key: value` or `map:`, got '", line, "'"));
      }
      std::string_view key = StripWhitespace(line.substr(0, colon));
      std::string_view value = StripWhitespace(line.substr(colon + 1));
      if (key == "map") {
        if (!value.empty()) return fail(line_no, "`map:` must be alone on its line");
        in_map = true;
        map_line = line_no;
      } else if (key == "name") {
        if (value.empty()) return fail(line_no, "name: must not be empty");
        g->name_ = std::string(value);
      } else if (key == "max_steps") {
        int v = 0;
        auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
        if (ec != std::errc() || end != value.data() + value.size() || v < 1 || v > 10000) {
          return fail(line_no, Cat("max_steps: expected an integer in [1, 10000], got '", value, "'"));
        }
        g->max_steps_ = v;
      } else if (key == "bump_cost") {
        double v = 0;
        auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
        if (ec != std::errc() || end != value.data() + value.size() || !std::isfinite(v) || v < 0 || v > 1) {
          return fail(line_no, Cat("bump_cost: expected a number in [0, 1], got '", value, "'"));
        }
        g->bump_cost_ = v;
      } else {
        return fail(line_no, Cat("unknown header key '", key, "' (known: name, max_steps, bump_cost, map)"));
      }
      continue;
    }
    std::vector<Cell> row;
    int col = 0;
    for (std::string_view tok : Split(line, " \t", true)) {
      ++col;
      Cell c;
      if (!ParseCell(tok, &c)) {
        return fail(line_no,
                    Cat("column ", col, ": unknown cell '", tok, "' (known: . X M A B S Gk Dk ak bk)"));
      }
      if (c.index >= kMaxGoals) {
        return fail(line_no, Cat("column ", col, ": goal index ", c.index, " out of range (at most ",
                                 kMaxGoals, " goals)"));
      }
      row.push_back(c);
    }
    if (!rows.empty() && row.size() != rows[0].size()) {
      return fail(line_no,
                  Cat("row has ", row.size(), " cells, expected ", rows[0].size(), " like the first row"));
    }
    if (static_cast<int>(row.size()) > kMaxSide) {
      return fail(line_no, Cat("row has ", row.size(), " cells, at most ", kMaxSide));
    }
    rows.push_back(std::move(row));
    row_lines.push_back(line_no);
  }
  if (!in_map) return fail(line_no, "no `map:` section");
  if (rows.empty()) return fail(map_line, "`map:` section has no rows");
  if (static_cast<int>(rows.size()) > kMaxSide) {
    return fail(row_lines[kMaxSide], Cat("map has more than ", kMaxSide, " rows"));
  }

  g->height_ = static_cast<int>(rows.size());
  g->width_ = static_cast<int>(rows[0].size());
  const int n = g->num_cells();
  g->goal_of_cell_.assign(n, -1);
  g->wall_.assign(n, 0);
  g->alice_key_.assign(n, -1);
  g->bob_key_.assign(n, -1);
  g->master_.assign(n, 0);
  std::vector<int> goal_cell(kMaxGoals, -1), goal_line(kMaxGoals, 0);
  std::vector<int8_t> goal_door(kMaxGoals, 0);
  int max_key = -1;
  int max_key_line = 0;
  bool any_master = false;
  std::vector<int> spawn_a, spawn_b;
  for (int y = 0; y < g->height_; ++y) {
    for (int x = 0; x < g->width_; ++x) {
      const Cell& c = rows[y][x];
      const int l = y * g->width_ + x;
      switch (c.kind) {
        case Cell::kFloor:
          break;
        case Cell::kWall:
          g->wall_[l] = 1;
          break;
        case Cell::kGoal:
        case Cell::kDoor:
          if (goal_cell[c.index] >= 0) {
            return fail(row_lines[y], Cat("column ", x + 1, ": goal ", c.index,
                                          " appears twice (first on line ", goal_line[c.index], ")"));
          }
          goal_cell[c.index] = l;
          goal_line[c.index] = row_lines[y];
          goal_door[c.index] = c.kind == Cell::kDoor ? 1 : 0;
          g->goal_of_cell_[l] = c.index;
          break;
        case Cell::kAliceKey:
        case Cell::kBobKey:
          (c.kind == Cell::kAliceKey ? g->alice_key_ : g->bob_key_)[l] = static_cast<int8_t>(c.index);
          if (c.index > max_key) {
            max_key = c.index;
            max_key_line = row_lines[y];
          }
          break;
        case Cell::kMaster:
          g->master_[l] = 1;
          any_master = true;
          break;
        case Cell::kSpawnA:
          spawn_a.push_back(l);
          break;
        case Cell::kSpawnB:
          spawn_b.push_back(l);
          break;
        case Cell::kSpawnBoth:
          spawn_a.push_back(l);
          spawn_b.push_back(l);
          break;
      }
    }
  }
  int num_goals = 0;
  while (num_goals < kMaxGoals && goal_cell[num_goals] >= 0) ++num_goals;
  for (int k = num_goals; k < kMaxGoals; ++k) {
    if (goal_cell[k] >= 0) {
      return fail(goal_line[k],
                  Cat("goal ", k, " given but goal ", num_goals, " is missing (goals are numbered 0..K-1)"));
    }
  }
  if (num_goals < 2) return fail(map_line, Cat("map needs at least 2 goals, has ", num_goals));
  if (max_key >= num_goals) {
    return fail(max_key_line, Cat("key for goal ", max_key, " but the map has only ", num_goals, " goals"));
  }
  g->goal_cells_.assign(goal_cell.begin(), goal_cell.begin() + num_goals);
  g->door_.assign(goal_door.begin(), goal_door.begin() + num_goals);

  // Holdings: none, master (if any), key k (if any key).
  g->num_holdings_ = 1;
  if (any_master) g->master_holding_ = g->num_holdings_++;
  if (max_key >= 0) {
    g->has_key_holdings_ = true;
    g->first_key_holding_ = g->num_holdings_;
    g->num_holdings_ += num_goals;
  }
  // Default spawn: every cell that is neither wall nor goal.
  for (int r = 0; r < 2; ++r) {
    auto& spawn = r == 0 ? spawn_a : spawn_b;
    if (spawn.empty()) {
      for (int l = 0; l < n; ++l) {
        if (!g->wall_[l] && g->goal_of_cell_[l] < 0) spawn.push_back(l);
      }
    }
    if (spawn.empty()) return fail(map_line, "map has no cell an agent could spawn on");
    g->spawns_[r] = spawn;  // holding none: state index == location
  }

  // Canonical text: header plus the rows as parsed.
  std::ostringstream os;
  os << "name: " << g->name_ << "\nmax_steps: " << g->max_steps_ << "\nbump_cost: " << g->bump_cost_
     << "\nmap:\n";
  for (const auto& row : rows) {
    for (size_t x = 0; x < row.size(); ++x) os << (x ? " " : "") << CellToken(row[x]);
    os << '\n';
  }
  g->map_text_ = os.str();
  g->BuildTables();
  return GamePtr(std::move(g));
}

void Game::BuildTables() {
  const int ns = num_states();
  table_.assign(static_cast<size_t>(2) * ns * kNumActions, Transition{});
  for (int r = 0; r < 2; ++r) {
    const auto role = static_cast<Role>(r);
    const auto& own_key = role == Role::kAlice ? alice_key_ : bob_key_;
    for (int s = 0; s < ns; ++s) {
      const int l = location(s);
      const int h = holding(s);
      const int x = l % width_;
      const int y = l / width_;
      for (int a = 0; a < kNumActions; ++a) {
        Transition& t = table_[(r * ns + s) * kNumActions + a];
        t.next = s;
        if (goal_of_cell_[l] >= 0 || a == kStay) continue;  // terminal or STAY: nothing happens
        const int nx = x + kDx[a];
        const int ny = y + kDy[a];
        if (nx < 0 || nx >= width_ || ny < 0 || ny >= height_ || wall_[ny * width_ + nx]) {
          t.bump = true;
          continue;
        }
        const int nl = ny * width_ + nx;
        const int goal = goal_of_cell_[nl];
        if (goal >= 0) {
          const bool open = !door_[goal] || (h == master_holding_ && h >= 0) ||
                            (has_key_holdings_ && h == first_key_holding_ + goal);
          if (!open) {
            t.bump = true;
            continue;
          }
          t.next = h * num_cells() + nl;
          t.goal = static_cast<int8_t>(goal);
          continue;
        }
        int nh = h;
        if (h == 0) {
          if (own_key[nl] >= 0) {
            nh = first_key_holding_ + own_key[nl];
          } else if (role == Role::kAlice && master_[nl]) {
            nh = master_holding_;
          }
        }
        t.picked = nh != h;
        t.next = nh * num_cells() + nl;
      }
    }
  }
}

}  // namespace tells
