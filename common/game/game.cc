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

// FromMap's parts: the header and the rows read line by line, then the cells placed on
// the game, its holdings and spawns set, and its canonical text written.
class MapReader {
 public:
  MapReader(std::string_view source, Game* g) : source_(source), g_(g) {}

  absl::Status Read(std::string_view text) {
    for (std::string_view raw : Split(text, "\n", false)) {
      ++line_no_;
      std::string_view line = StripWhitespace(raw);
      if (line.empty() || line[0] == '#') continue;
      if (auto st = in_map_ ? Row(line) : Header(line); !st.ok()) return st;
    }
    if (!in_map_) return Fail(line_no_, "no `map:` section");
    if (rows_.empty()) return Fail(map_line_, "`map:` section has no rows");
    if (static_cast<int>(rows_.size()) > kMaxSide) {
      return Fail(row_lines_[kMaxSide], Cat("map has more than ", kMaxSide, " rows"));
    }
    return absl::OkStatus();
  }

  absl::Status Build() {
    g_->height_ = static_cast<int>(rows_.size());
    g_->width_ = static_cast<int>(rows_[0].size());
    const int n = g_->num_cells();
    g_->goal_of_cell_.assign(n, -1);
    g_->wall_.assign(n, 0);
    g_->alice_key_.assign(n, -1);
    g_->bob_key_.assign(n, -1);
    g_->master_.assign(n, 0);
    goal_cell_.assign(kMaxGoals, -1);
    goal_line_.assign(kMaxGoals, 0);
    goal_door_.assign(kMaxGoals, 0);
    for (int y = 0; y < g_->height_; ++y) {
      for (int x = 0; x < g_->width_; ++x) {
        if (auto st = Place(rows_[y][x], x, y); !st.ok()) return st;
      }
    }
    if (auto st = Goals(); !st.ok()) return st;
    Holdings();
    if (auto st = Spawns(); !st.ok()) return st;
    g_->map_text_ = CanonicalText();
    return absl::OkStatus();
  }

 private:
  absl::Status Fail(int line, std::string_view what) const {
    return absl::InvalidArgumentError(Cat(source_, ":", line, ": ", what));
  }

  // A `key: value` line before `map:`. A line that is not one is not quoted: the file may
  // be any file at all, given as a map by mistake or on purpose, and the error is sent back.
  absl::Status Header(std::string_view line) {
    auto colon = line.find(':');
    if (colon == std::string_view::npos)
      return Fail(line_no_, "expected `key: value` or `map:` (is this a map file?)");
    std::string_view key = StripWhitespace(line.substr(0, colon));
    std::string_view value = StripWhitespace(line.substr(colon + 1));
    if (key == "map") {
      if (!value.empty()) return Fail(line_no_, "`map:` must be alone on its line");
      in_map_ = true;
      map_line_ = line_no_;
    } else if (key == "name") {
      if (value.empty()) return Fail(line_no_, "name: must not be empty");
      g_->name_ = std::string(value);
    } else if (key == "max_steps") {
      int v = 0;
      auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
      if (ec != std::errc() || end != value.data() + value.size() || v < 1 || v > 10000) {
        return Fail(line_no_, Cat("max_steps: expected an integer in [1, 10000], got '", value, "'"));
      }
      g_->max_steps_ = v;
    } else if (key == "bump_cost") {
      double v = 0;
      auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
      if (ec != std::errc() || end != value.data() + value.size() || !std::isfinite(v) || v < 0 || v > 1) {
        return Fail(line_no_, Cat("bump_cost: expected a number in [0, 1], got '", value, "'"));
      }
      g_->bump_cost_ = v;
    } else {
      return Fail(line_no_,
                  "unknown header key (known: name, max_steps, bump_cost, map; is this a map file?)");
    }
    return absl::OkStatus();
  }

  // A row of cells after `map:`.
  absl::Status Row(std::string_view line) {
    std::vector<Cell> row;
    int col = 0;
    for (std::string_view tok : Split(line, " \t", true)) {
      ++col;
      Cell c;
      if (!ParseCell(tok, &c)) {
        return Fail(line_no_,
                    Cat("column ", col, ": unknown cell '", tok, "' (known: . X M A B S Gk Dk ak bk)"));
      }
      if (c.index >= kMaxGoals) {
        return Fail(line_no_, Cat("column ", col, ": goal index ", c.index, " out of range (at most ",
                                  kMaxGoals, " goals)"));
      }
      row.push_back(c);
    }
    if (!rows_.empty() && row.size() != rows_[0].size()) {
      return Fail(line_no_,
                  Cat("row has ", row.size(), " cells, expected ", rows_[0].size(), " like the first row"));
    }
    if (static_cast<int>(row.size()) > kMaxSide) {
      return Fail(line_no_, Cat("row has ", row.size(), " cells, at most ", kMaxSide));
    }
    rows_.push_back(std::move(row));
    row_lines_.push_back(line_no_);
    return absl::OkStatus();
  }

  absl::Status Place(const Cell& c, int x, int y) {
    const int l = y * g_->width_ + x;
    switch (c.kind) {
      case Cell::kFloor:
        break;
      case Cell::kWall:
        g_->wall_[l] = 1;
        break;
      case Cell::kGoal:
      case Cell::kDoor:
        if (goal_cell_[c.index] >= 0) {
          return Fail(row_lines_[y], Cat("column ", x + 1, ": goal ", c.index,
                                         " appears twice (first on line ", goal_line_[c.index], ")"));
        }
        goal_cell_[c.index] = l;
        goal_line_[c.index] = row_lines_[y];
        goal_door_[c.index] = c.kind == Cell::kDoor ? 1 : 0;
        g_->goal_of_cell_[l] = c.index;
        break;
      case Cell::kAliceKey:
      case Cell::kBobKey:
        (c.kind == Cell::kAliceKey ? g_->alice_key_ : g_->bob_key_)[l] = static_cast<int8_t>(c.index);
        if (c.index > max_key_) {
          max_key_ = c.index;
          max_key_line_ = row_lines_[y];
        }
        break;
      case Cell::kMaster:
        g_->master_[l] = 1;
        any_master_ = true;
        break;
      case Cell::kSpawnA:
        spawn_[0].push_back(l);
        break;
      case Cell::kSpawnB:
        spawn_[1].push_back(l);
        break;
      case Cell::kSpawnBoth:
        spawn_[0].push_back(l);
        spawn_[1].push_back(l);
        break;
    }
    return absl::OkStatus();
  }

  // Goals are numbered 0..K-1, at least 2, and every key opens one of them.
  absl::Status Goals() {
    int num_goals = 0;
    while (num_goals < kMaxGoals && goal_cell_[num_goals] >= 0) ++num_goals;
    for (int k = num_goals; k < kMaxGoals; ++k) {
      if (goal_cell_[k] >= 0) {
        return Fail(goal_line_[k], Cat("goal ", k, " given but goal ", num_goals,
                                       " is missing (goals are numbered 0..K-1)"));
      }
    }
    if (num_goals < 2) return Fail(map_line_, Cat("map needs at least 2 goals, has ", num_goals));
    if (max_key_ >= num_goals) {
      return Fail(max_key_line_,
                  Cat("key for goal ", max_key_, " but the map has only ", num_goals, " goals"));
    }
    g_->goal_cells_.assign(goal_cell_.begin(), goal_cell_.begin() + num_goals);
    g_->door_.assign(goal_door_.begin(), goal_door_.begin() + num_goals);
    return absl::OkStatus();
  }

  // Holdings: none, master (if any), key k (if any key).
  void Holdings() {
    g_->num_holdings_ = 1;
    if (any_master_) g_->master_holding_ = g_->num_holdings_++;
    if (max_key_ >= 0) {
      g_->has_key_holdings_ = true;
      g_->first_key_holding_ = g_->num_holdings_;
      g_->num_holdings_ += g_->num_goals();
    }
  }

  // An agent with no spawn cell of its own spawns on every cell that is neither wall nor goal.
  absl::Status Spawns() {
    for (int r = 0; r < 2; ++r) {
      auto& spawn = spawn_[r];
      if (spawn.empty()) {
        for (int l = 0; l < g_->num_cells(); ++l) {
          if (!g_->wall_[l] && g_->goal_of_cell_[l] < 0) spawn.push_back(l);
        }
      }
      if (spawn.empty()) return Fail(map_line_, "map has no cell an agent could spawn on");
      g_->spawns_[r] = spawn;  // holding none: state index == location
    }
    return absl::OkStatus();
  }

  // The header and the rows as parsed.
  std::string CanonicalText() const {
    std::ostringstream os;
    os << "name: " << g_->name_ << "\nmax_steps: " << g_->max_steps_ << "\nbump_cost: " << g_->bump_cost_
       << "\nmap:\n";
    for (const auto& row : rows_) {
      for (size_t x = 0; x < row.size(); ++x) os << (x ? " " : "") << CellToken(row[x]);
      os << '\n';
    }
    return os.str();
  }

  const std::string_view source_;
  Game* const g_;
  std::vector<std::vector<Cell>> rows_;
  std::vector<int> row_lines_;
  bool in_map_ = false;
  int line_no_ = 0;
  int map_line_ = 0;
  std::vector<int> goal_cell_, goal_line_;
  std::vector<int8_t> goal_door_;
  int max_key_ = -1;
  int max_key_line_ = 0;
  bool any_master_ = false;
  std::vector<int> spawn_[2];
};

absl::StatusOr<GamePtr> Game::FromMap(std::string_view text, std::string_view source) {
  std::shared_ptr<Game> g(new Game());
  g->name_ = "custom";
  MapReader reader(source, g.get());
  if (auto st = reader.Read(text); !st.ok()) return st;
  if (auto st = reader.Build(); !st.ok()) return st;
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
