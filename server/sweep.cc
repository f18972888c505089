#include "server/sweep.h"

#include <optional>
#include <set>

#include "common/base/printable.h"
#include "common/base/status.h"
#include "common/base/strings.h"
#include "common/base/utf8.h"
#include "common/job/job.h"
#include "server/seed_splice.h"
#include "server/yaml_values.h"

namespace tells {
namespace {

using json = nlohmann::json;

// Values with the node each came from, for error messages.
using Values = std::vector<std::pair<json, YAML::Node>>;

// One grid axis: a field and its values.
struct Axis {
  std::string field;
  Values values;
};

// A section (alice: or bob:): its axes and its seeds.
struct Section {
  std::vector<Axis> axes;
  Values seeds;
  size_t jobs() const {
    size_t n = seeds.size();
    for (const auto& a : axes) n *= a.values.size();
    return n;
  }
};

// The Cartesian product of the axes, in the order they appear (last varies fastest).
std::vector<json> Grid(const std::vector<Axis>& axes) {
  std::vector<json> out = {json::object()};
  for (const auto& axis : axes) {
    std::vector<json> next;
    for (const auto& partial : out) {
      for (const auto& [value, node] : axis.values) {
        json j = partial;
        j[axis.field] = value;
        next.push_back(std::move(j));
      }
    }
    out = std::move(next);
  }
  return out;
}

// A document as stored: compact, its buffer no larger than it (a 100,000-job sweep is
// held whole until it is stored).
std::string Fitted(const json& j) {
  std::string s = j.dump();
  s.shrink_to_fit();
  return s;
}

class Expander {
 public:
  Expander(std::string_view source, const std::map<std::string, std::string>& files,
           const SweepLimits& limits)
      : source_(source), files_(files), limits_(limits) {}

  absl::StatusOr<SweepPlan> Run(const YAML::Node& root) {
    SweepPlan plan;
    std::optional<YAML::Node> alice_node, bob_node, observer_node;
    RETURN_IF_ERROR(ReadTop(root, &plan, &alice_node, &bob_node, &observer_node));
    Section alice, bob, observer;
    RETURN_IF_ERROR(ReadSection(*alice_node, Role::kAlice, &alice));
    if (alice.seeds.empty()) alice.seeds.emplace_back(json(1), *alice_node);
    if (bob_node) RETURN_IF_ERROR(ReadSection(*bob_node, Role::kBob, &bob));
    RETURN_IF_ERROR(ReadObserver(observer_node, &observer));
    const double total = static_cast<double>(alice.jobs()) *
                         (1.0 + static_cast<double>(bob.jobs()) + static_cast<double>(observer.jobs()));
    if (total > static_cast<double>(limits_.max_jobs)) {
      return FailAt(source_, root, "sweep",
                    Cat("expands to ", static_cast<int64_t>(total), " jobs, more than the limit of ",
                        limits_.max_jobs));
    }
    plan.alices.reserve(alice.jobs());
    plan.bobs.reserve(alice.jobs() * bob.jobs());
    plan.observers.reserve(alice.jobs() * observer.jobs());
    const std::vector<std::string> bob_configs = FollowerConfigs(bob, Role::kBob);
    const std::vector<std::string> observer_configs = FollowerConfigs(observer, Role::kObserver);
    for (const auto& config : Grid(alice.axes)) {
      RETURN_IF_ERROR(InTime());
      RETURN_IF_ERROR(AddAlices(config, alice.seeds, bob_configs, observer_configs, &plan));
    }
    return plan;
  }

  absl::Status InTime() const {
    if (absl::Now() < limits_.deadline) return absl::OkStatus();
    return absl::DeadlineExceededError(
        Cat(source_, ": the call's deadline passed while its jobs were made; nothing was stored"));
  }

 private:
  absl::Status ReadTop(const YAML::Node& root, SweepPlan* plan, std::optional<YAML::Node>* alice,
                       std::optional<YAML::Node>* bob, std::optional<YAML::Node>* observer) {
    if (!root.IsMap())
      return FailAt(source_, root, "sweep", "expected a mapping with name, game, alice and bob");
    // A node iterator's -> gives a temporary: names and values are read from the pair the
    // loop holds, which outlives the body.
    for (const auto& member : root) {
      const std::string key = member.first.as<std::string>();
      const YAML::Node& v = member.second;
      if (key == "name") {
        if (!v.IsScalar() || v.Scalar().empty())
          return FailAt(source_, v, "name", "expected a non-empty string");
        if (auto st = CheckName(v.Scalar()); !st.ok()) return FailAt(source_, v, "name", MessageOf(st));
        plan->name = v.Scalar();
      } else if (key == "game") {
        RETURN_IF_ERROR(SetGame(v));
      } else if (key == "priority") {
        const json p = v.IsScalar() ? ScalarToJson(v) : json();
        if (!p.is_number_integer() || p.get<int64_t>() < -1000 || p.get<int64_t>() > 1000) {
          return FailAt(source_, v, "priority", "expected an integer in [-1000, 1000]");
        }
        plan->priority = static_cast<int32_t>(p.get<int64_t>());
      } else if (key == "alice" || key == "bob" || key == "observer") {
        *(key == "alice" ? alice : (key == "bob" ? bob : observer)) = v;
      } else {
        return FailAt(source_, member.first, key,
                      "unknown field (known: name, game, priority, alice, bob, observer)");
      }
    }
    if (plan->name.empty()) return FailAt(source_, root, "name", "required");
    if (game_.empty()) return FailAt(source_, root, "game", "required");
    if (!*alice) return FailAt(source_, root, "alice", "required");
    return absl::OkStatus();
  }

  absl::Status SetGame(const YAML::Node& v) {
    if (!v.IsScalar() || v.Scalar().empty())
      return FailAt(source_, v, "game", "expected nav5x5, keydoor or a map file");
    game_ = v.Scalar();
    if (Game::IsBuiltin(game_)) return absl::OkStatus();
    auto it = files_.find(game_);
    if (it == files_.end()) {
      if (game_.find('/') == std::string::npos && game_.find('.') == std::string::npos) {
        return FailAt(source_, v, "game",
                      Cat("unknown game '", game_, "' (built-in: nav5x5, keydoor; or a map file)"));
      }
      return FailAt(source_, v, "game", Cat("map file '", game_, "' was not sent with the sweep"));
    }
    auto g = Game::FromMap(it->second, game_);
    if (!g.ok()) return FailAt(source_, v, "game", MessageOf(g.status()));
    map_ = (*g)->map_text();
    return absl::OkStatus();
  }

  json BaseJob(Role role) const {
    json j = {{"role", RoleName(role)}, {"game", game_}};
    if (!map_.empty()) j["map"] = map_;
    return j;
  }

  absl::Status ReadSection(const YAML::Node& section, Role role, Section* out) {
    const std::string name(RoleName(role));
    if (!section.IsMap()) return FailAt(source_, section, name, "expected a mapping of hyper-parameters");
    const char* seed_key = role == Role::kAlice ? "seeds" : "per_alice";
    for (const auto& member : section) {
      const std::string key = member.first.as<std::string>();
      const YAML::Node& v = member.second;
      const std::string field = Cat(name, ".", key);
      if (key == seed_key) {
        RETURN_IF_ERROR(ReadSeeds(v, field, role, &out->seeds));
        continue;
      }
      const FieldSpec* spec = FindField(key);
      if (spec == nullptr || !spec->in_sweep || !HasField(*spec, role)) {
        std::vector<std::string> known = SweepFieldNames(role);
        known.emplace_back(seed_key);
        return FailAt(source_, member.first, field, Cat("unknown field (known: ", Join(known, ", "), ")"));
      }
      Axis axis{key, {}};
      RETURN_IF_ERROR(ReadValues(v, field, &axis.values));
      for (const auto& [value, node] : axis.values) {
        if (auto read = ReadFieldValue(*spec, value); !read.ok())
          return FailAt(source_, node, field, MessageOf(read.status()));
      }
      out->axes.push_back(std::move(axis));
    }
    return absl::OkStatus();
  }

  // Observers are asked for like Bobs: none without the section, one (seed 1) per Alice
  // with `observer: true` or a mapping that sets no per_alice.
  absl::Status ReadObserver(const std::optional<YAML::Node>& node, Section* out) {
    if (!node) return absl::OkStatus();
    if (node->IsScalar()) {
      const json on = ScalarToJson(*node);
      if (!on.is_boolean())
        return FailAt(source_, *node, "observer", "expected true, false or a mapping of observer fields");
      if (on.get<bool>()) out->seeds.emplace_back(json(1), *node);
      return absl::OkStatus();
    }
    RETURN_IF_ERROR(ReadSection(*node, Role::kObserver, out));
    if (out->seeds.empty()) out->seeds.emplace_back(json(1), *node);
    return absl::OkStatus();
  }

  // A scalar is one value, a list a grid axis.
  absl::Status ReadValues(const YAML::Node& v, const std::string& field, Values* values) {
    if (v.IsScalar()) {
      values->emplace_back(ScalarToJson(v), v);
      return absl::OkStatus();
    }
    if (!v.IsSequence()) return FailAt(source_, v, field, "expected a value or a list of values");
    if (v.size() == 0) return FailAt(source_, v, field, "empty list");
    for (const auto& e : v) {
      if (!e.IsScalar()) return FailAt(source_, e, field, "list entries must be scalars");
      values->emplace_back(ScalarToJson(e), e);
    }
    return absl::OkStatus();
  }

  absl::Status ReadSeeds(const YAML::Node& v, const std::string& field, Role role, Values* seeds) {
    const bool alice = role == Role::kAlice;
    if (v.IsScalar()) {
      const json n = ScalarToJson(v);
      const int64_t lo = alice ? 1 : 0;
      if (!n.is_number_integer() || n.get<int64_t>() < lo || n.get<int64_t>() > 100000) {
        return FailAt(source_, v, field,
                      Cat("expected a count in [", lo, ", 100000]", alice ? " or a list of seeds" : ""));
      }
      for (int64_t s = 1; s <= n.get<int64_t>(); ++s) seeds->emplace_back(json(s), v);
      return absl::OkStatus();
    }
    if (!alice || !v.IsSequence() || v.size() == 0) {
      return FailAt(source_, v, field,
                    alice ? "expected a count or a non-empty list of seeds" : "expected a count");
    }
    std::set<int64_t> seen;
    const FieldSpec& seed = FieldOf(Field::kSeed);
    for (const auto& e : v) {
      const json s = e.IsScalar() ? ScalarToJson(e) : json();
      if (!s.is_number_integer() || !ReadFieldValue(seed, s).ok()) {
        return FailAt(source_, e, field, "seeds are integers in [0, 2^53]");
      }
      if (!seen.insert(s.get<int64_t>()).second)
        return FailAt(source_, e, field, Cat("seed ", s.dump(), " repeated"));
      seeds->emplace_back(s, e);
    }
    return absl::OkStatus();
  }

  // A Bob's (or an observer's) document does not depend on his Alice: each is made once.
  std::vector<std::string> FollowerConfigs(const Section& section, Role role) const {
    std::vector<std::string> out;
    out.reserve(section.jobs());
    for (const auto& config : Grid(section.axes)) {
      for (const auto& [seed, node] : section.seeds) {
        json b = BaseJob(role);
        for (const auto& [k, v] : config.items()) b[k] = v;
        b["seed"] = seed;
        out.push_back(Fitted(b));
      }
    }
    return out;
  }

  // The Alices of one grid point, a seed each, and each Alice's Bobs and observers. They are parsed
  // once: a seed changes nothing in the normalised job but itself, so the others'
  // documents and keys are the first's with the seed's digits in its place.
  absl::Status AddAlices(const json& config, const Values& seeds, const std::vector<std::string>& bob_configs,
                         const std::vector<std::string>& observer_configs, SweepPlan* plan) {
    std::optional<JobSpec> first;
    std::optional<SeedSplice> splice;
    size_t made = 0;
    for (const auto& [seed, node] : seeds) {
      if (++made % 256 == 0) RETURN_IF_ERROR(InTime());
      if (!first) {
        json job = BaseJob(Role::kAlice);
        for (const auto& [k, v] : config.items()) job[k] = v;
        job["seed"] = seed;
        ASSIGN_OR_RETURN(first, ParseJob(job, Where(source_, node.Mark()), "."));
        plan->alices.push_back(PlannedAlice{Fitted(first->normalized), first->key});
        if (seeds.size() > 1) splice = SeedSplice::Of(first->normalized);
      } else if (splice) {
        plan->alices.push_back(splice->Job(seed.get<int64_t>()));
      } else {
        first->normalized["seed"] = seed.get<int64_t>();
        first->key = JobKey(first->normalized);
        plan->alices.push_back(PlannedAlice{Fitted(first->normalized), first->key});
      }
      for (const auto& b : bob_configs) plan->bobs.push_back(PlannedBob{plan->alices.size() - 1, b});
      for (const auto& o : observer_configs)
        plan->observers.push_back(PlannedBob{plan->alices.size() - 1, o});
    }
    return absl::OkStatus();
  }

  std::string_view source_;
  const std::map<std::string, std::string>& files_;
  const SweepLimits& limits_;
  std::string game_;
  std::string map_;
};

// Names and values from the sweep and its map files are stored and sent back as text:
// they must be UTF-8.
absl::Status CheckUtf8(std::string_view name, std::string_view text) {
  const size_t ok = Utf8ValidPrefix(text);
  if (ok == text.size()) return absl::OkStatus();
  return absl::InvalidArgumentError(Cat(name, ":", LineColumn(text, ok), ": not UTF-8 text"));
}

}  // namespace

std::vector<std::string> SweepDocuments(std::string_view text) {
  std::vector<std::string> docs;
  std::string current;
  int line = 0;
  for (std::string_view l : Split(text, "\n", false)) {
    ++line;
    if (l == "---" || l.rfind("--- ", 0) == 0) {
      if (current.find_first_not_of(" \n\t") != std::string::npos) docs.push_back(current);
      current = std::string(static_cast<size_t>(line), '\n');  // the next document starts on the next line
      continue;
    }
    current.append(l).push_back('\n');
  }
  if (current.find_first_not_of(" \n\t") != std::string::npos) docs.push_back(current);
  return docs;
}

absl::StatusOr<SweepPlan> ExpandSweep(std::string_view yaml, std::string_view source,
                                      const std::map<std::string, std::string>& files,
                                      const SweepLimits& limits) {
  if (yaml.size() > limits.max_yaml_bytes) {
    return absl::InvalidArgumentError(Cat(source, ": sweep file is ", yaml.size(),
                                          " bytes, more than the limit of ", limits.max_yaml_bytes));
  }
  RETURN_IF_ERROR(CheckUtf8(source, yaml));
  for (const auto& [path, text] : files) RETURN_IF_ERROR(CheckUtf8(path, text));
  YAML::Node root;
  try {
    root = YAML::Load(std::string(yaml));
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(Cat(Where(source, e.mark), ": syntax: ", e.msg));
  }
  try {
    return Expander(source, files, limits).Run(root);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(Cat(Where(source, e.mark), ": ", e.msg));
  }
}

}  // namespace tells
