#include "server/sweep.h"

#include <yaml-cpp/yaml.h>

#include <charconv>
#include <cmath>
#include <limits>
#include <optional>
#include <set>

#include "common/base/sha256.h"
#include "common/base/strings.h"
#include "common/base/utf8.h"
#include "nlohmann/json.hpp"
#include "worker/job/job.h"

namespace tells {
namespace {

using json = nlohmann::json;

std::string Where(std::string_view source, const YAML::Mark& m) {
  return Cat(source, ":", m.line + 1, ":", m.column + 1);
}

absl::Status Fail(std::string_view source, const YAML::Node& at, std::string_view field,
                  std::string_view why) {
  return absl::InvalidArgumentError(Cat(Where(source, at.Mark()), ": ", field, ": ", why));
}

// A YAML scalar as JSON: quoted scalars are strings; plain ones are booleans, integers,
// numbers (including .nan and .inf) or strings, as YAML 1.2's core schema reads them.
json ScalarToJson(const YAML::Node& n) {
  const std::string& s = n.Scalar();
  if (n.Tag() == "!") return s;
  if (s == "true" || s == "True" || s == "TRUE") return true;
  if (s == "false" || s == "False" || s == "FALSE") return false;
  if (s == "null" || s == "~" || s.empty()) return nullptr;
  int64_t i = 0;
  auto [iend, iec] = std::from_chars(s.data(), s.data() + s.size(), i);
  if (iec == std::errc() && iend == s.data() + s.size()) return i;
  const std::string lower = [&] {
    std::string l = s;
    for (char& c : l) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return l;
  }();
  if (lower == ".nan") return std::numeric_limits<double>::quiet_NaN();
  if (lower == ".inf" || lower == "+.inf") return std::numeric_limits<double>::infinity();
  if (lower == "-.inf") return -std::numeric_limits<double>::infinity();
  double d = 0;
  auto [dend, dec] = std::from_chars(s.data(), s.data() + s.size(), d);
  if (dec == std::errc() && dend == s.data() + s.size()) return d;
  return s;
}

// Job fields a sweep may set per role (the rest are the sweep's to fill in).
const std::set<std::string>& SweepFields(bool alice) {
  static const std::set<std::string> a = {
      "regularizer", "beta",           "steps",         "max_episode_steps",
      "lr",          "adam_beta1",     "adam_beta2",    "adam_eps",
      "gamma",       "value_weight",   "entropy_start", "entropy_end",
      "init_std",    "info_in_return", "iw_clip",       "base_policy"};
  static const std::set<std::string> b = {"steps",         "max_episode_steps", "lr",     "adam_beta1",
                                          "adam_beta2",    "adam_eps",          "gamma",  "value_weight",
                                          "entropy_start", "entropy_end",       "hidden", "eval_episodes"};
  return alice ? a : b;
}

// One grid axis: a field and its values, each with the node it came from.
struct Axis {
  std::string field;
  std::vector<std::pair<json, YAML::Node>> values;
};

// The document (keys sorted, as stored) and the key text (the normalised job's own order,
// as JobKey hashes it) of a job whose seed is a placeholder, cut around the seed's value:
// a job that differs only in its seed is the two halves with its digits between them,
// the same bytes the JSON writer gives (Sweep.EverySeedsJobIsWhatParsingItAloneGives).
class SeedSplice {
 public:
  static std::optional<SeedSplice> Of(nlohmann::ordered_json normalized) {
    normalized["seed"] = kPlaceholder;
    SeedSplice s;
    if (!Cut(json(normalized).dump(), &s.doc_head_, &s.doc_tail_)) return std::nullopt;
    if (!Cut(Cat(kTrainingVersion, "\n", normalized.dump()), &s.key_head_, &s.key_tail_)) return std::nullopt;
    return s;
  }
  PlannedAlice Job(int64_t seed) const {
    char digits[24];
    const auto end = std::to_chars(digits, digits + sizeof digits, seed).ptr;
    const std::string_view d(digits, static_cast<size_t>(end - digits));
    std::string doc;
    doc.reserve(doc_head_.size() + d.size() + doc_tail_.size());
    doc.append(doc_head_).append(d).append(doc_tail_);
    return PlannedAlice{std::move(doc), Sha256Hex(Cat(key_head_, d), key_tail_)};
  }

 private:
  static constexpr int64_t kPlaceholder = std::numeric_limits<int64_t>::min();
  // Splits `text` around its one `"seed":<placeholder>` value.
  static bool Cut(const std::string& text, std::string* head, std::string* tail) {
    const std::string member = Cat("\"seed\":", kPlaceholder);
    const size_t at = text.find(member);
    if (at == std::string::npos || text.find(member, at + 1) != std::string::npos) return false;
    const size_t value = at + member.size() - Cat(kPlaceholder).size();
    *head = text.substr(0, value);
    *tail = text.substr(at + member.size());
    return true;
  }
  std::string doc_head_, doc_tail_, key_head_, key_tail_;
};

class Expander {
 public:
  Expander(std::string_view source, const std::map<std::string, std::string>& files,
           const SweepLimits& limits)
      : source_(source), files_(files), limits_(limits) {}

  absl::StatusOr<SweepPlan> Run(const YAML::Node& root) {
    if (!root.IsMap())
      return Fail(source_, root, "sweep", "expected a mapping with name, game, alice and bob");
    SweepPlan plan;
    YAML::Node alice, bob;
    bool has_alice = false;
    bool has_bob = false;
    // A node iterator's -> gives a temporary: the member names and values are read from
    // the pair the loop holds, which outlives the body.
    for (const auto& member : root) {
      const std::string key = member.first.as<std::string>();
      const YAML::Node& v = member.second;
      if (key == "name") {
        if (!v.IsScalar() || v.Scalar().empty())
          return Fail(source_, v, "name", "expected a non-empty string");
        plan.name = v.Scalar();
        if (plan.name.size() > 200) return Fail(source_, v, "name", "longer than 200 characters");
      } else if (key == "game") {
        if (auto st = SetGame(v); !st.ok()) return st;
      } else if (key == "priority") {
        const json p = v.IsScalar() ? ScalarToJson(v) : json();
        if (!p.is_number_integer() || p.get<int64_t>() < -1000 || p.get<int64_t>() > 1000) {
          return Fail(source_, v, "priority", "expected an integer in [-1000, 1000]");
        }
        plan.priority = static_cast<int32_t>(p.get<int64_t>());
      } else if (key == "alice") {
        alice = v;
        has_alice = true;
      } else if (key == "bob") {
        bob = v;
        has_bob = true;
      } else {
        return Fail(source_, member.first, key, "unknown field (known: name, game, priority, alice, bob)");
      }
    }
    if (plan.name.empty()) return Fail(source_, root, "name", "required");
    if (game_.empty()) return Fail(source_, root, "game", "required");
    if (!has_alice) return Fail(source_, root, "alice", "required");

    std::vector<Axis> alice_axes;
    std::vector<std::pair<json, YAML::Node>> seeds;
    if (auto st = ReadSection(alice, "alice", true, &alice_axes, &seeds); !st.ok()) return st;
    if (seeds.empty()) seeds.emplace_back(json(1), alice);
    std::vector<Axis> bob_axes;
    std::vector<std::pair<json, YAML::Node>> bob_seeds;
    if (has_bob) {
      if (auto st = ReadSection(bob, "bob", false, &bob_axes, &bob_seeds); !st.ok()) return st;
    }

    size_t alice_count = seeds.size();
    for (const auto& a : alice_axes) alice_count *= a.values.size();
    size_t bob_count = bob_seeds.size();
    for (const auto& a : bob_axes) bob_count *= a.values.size();
    const double total = static_cast<double>(alice_count) * (1.0 + static_cast<double>(bob_count));
    if (total > static_cast<double>(limits_.max_jobs)) {
      return Fail(source_, root, "sweep",
                  Cat("expands to ", static_cast<int64_t>(total), " jobs, more than the limit of ",
                      limits_.max_jobs));
    }

    // Sized once and shrunk to fit: a 100,000-job sweep is held whole until it is stored.
    plan.alices.reserve(alice_count);
    plan.bobs.reserve(alice_count * bob_count);
    auto fitted = [](const json& j) {
      std::string s = j.dump();
      s.shrink_to_fit();
      return s;
    };
    // A Bob's document does not depend on her Alice: each is made once.
    std::vector<std::string> bob_configs;
    bob_configs.reserve(bob_count);
    for (const auto& bconfig : Grid(bob_axes)) {
      for (const auto& [bseed, bnode] : bob_seeds) {
        json b = BaseJob(false);
        for (const auto& [k, v] : bconfig.items()) b[k] = v;
        b["seed"] = bseed;
        bob_configs.push_back(fitted(b));
      }
    }
    for (const auto& config : Grid(alice_axes)) {
      // Jobs that differ only in their seed are parsed once: the seeds are checked
      // already, and a seed changes nothing in the normalised job but itself. Their
      // documents and keys are the first's with the seed's digits in its place.
      std::optional<JobSpec> first;
      std::optional<SeedSplice> splice;
      for (const auto& [seed, node] : seeds) {
        if (!first) {
          json job = BaseJob(true);
          for (const auto& [k, v] : config.items()) job[k] = v;
          job["seed"] = seed;
          auto spec = ParseJob(job, Where(source_, node.Mark()), ".");
          if (!spec.ok()) return spec.status();
          first = *std::move(spec);
          plan.alices.push_back(PlannedAlice{fitted(first->normalized), first->key});
          if (seeds.size() > 1) splice = SeedSplice::Of(first->normalized);
        } else if (splice) {
          plan.alices.push_back(splice->Job(seed.get<int64_t>()));
        } else {
          first->normalized["seed"] = seed.get<int64_t>();
          first->key = JobKey(first->normalized);
          plan.alices.push_back(PlannedAlice{fitted(first->normalized), first->key});
        }
        for (const auto& b : bob_configs) plan.bobs.push_back(PlannedBob{plan.alices.size() - 1, b});
      }
    }
    return plan;
  }

 private:
  absl::Status SetGame(const YAML::Node& v) {
    if (!v.IsScalar() || v.Scalar().empty())
      return Fail(source_, v, "game", "expected nav5x5, keydoor or a map file");
    game_ = v.Scalar();
    if (Game::IsBuiltin(game_)) return absl::OkStatus();
    auto it = files_.find(game_);
    if (it == files_.end()) {
      if (game_.find('/') == std::string::npos && game_.find('.') == std::string::npos) {
        return Fail(source_, v, "game",
                    Cat("unknown game '", game_, "' (built-in: nav5x5, keydoor; or a map file)"));
      }
      return Fail(source_, v, "game", Cat("map file '", game_, "' was not sent with the sweep"));
    }
    auto g = Game::FromMap(it->second, game_);
    if (!g.ok()) return Fail(source_, v, "game", std::string(g.status().message()));
    map_ = (*g)->map_text();
    return absl::OkStatus();
  }

  json BaseJob(bool alice) const {
    json j = {{"role", alice ? "alice" : "bob"}, {"game", game_}};
    if (!map_.empty()) j["map"] = map_;
    return j;
  }

  // Validates one value of `field` by parsing a job that sets only it.
  absl::Status CheckValue(bool alice, const std::string& field, const json& value, const YAML::Node& at) {
    json job = BaseJob(alice);
    job[field] = value;
    if (!alice) job["alice_policy"] = UniformPolicy();
    auto spec = ParseJob(job, Where(source_, at.Mark()), ".");
    return spec.status();
  }

  json UniformPolicy() {
    if (uniform_.is_null()) {
      auto g = map_.empty() ? Game::Builtin(game_) : Game::FromMap(map_, game_);
      const GamePtr game = *g;
      json pi = json::array();
      for (int h = 0; h < game->num_goals(); ++h) {
        pi.push_back(json::array());
        for (int s = 0; s < game->num_states(); ++s) pi[h].push_back({0.2, 0.2, 0.2, 0.2, 0.2});
      }
      uniform_ = {{"pi", pi}};
    }
    return uniform_;
  }

  absl::Status ReadSection(const YAML::Node& section, const char* name, bool alice, std::vector<Axis>* axes,
                           std::vector<std::pair<json, YAML::Node>>* seeds) {
    if (!section.IsMap()) return Fail(source_, section, name, "expected a mapping of hyper-parameters");
    const char* seed_key = alice ? "seeds" : "per_alice";
    for (const auto& member : section) {
      const std::string key = member.first.as<std::string>();
      const YAML::Node& v = member.second;
      const std::string field = Cat(name, ".", key);
      if (key == seed_key) {
        if (auto st = ReadSeeds(v, field, alice, seeds); !st.ok()) return st;
        continue;
      }
      if (!SweepFields(alice).contains(key)) {
        std::vector<std::string> known(SweepFields(alice).begin(), SweepFields(alice).end());
        known.emplace_back(seed_key);
        return Fail(source_, member.first, field, Cat("unknown field (known: ", Join(known, ", "), ")"));
      }
      Axis axis{key, {}};
      if (v.IsSequence()) {
        if (v.size() == 0) return Fail(source_, v, field, "empty list");
        for (const auto& e : v) {
          if (!e.IsScalar()) return Fail(source_, e, field, "list entries must be scalars");
          axis.values.emplace_back(ScalarToJson(e), e);
        }
      } else if (v.IsScalar()) {
        axis.values.emplace_back(ScalarToJson(v), v);
      } else {
        return Fail(source_, v, field, "expected a value or a list of values");
      }
      for (const auto& [value, node] : axis.values) {
        if (auto st = CheckValue(alice, key, value, node); !st.ok()) {
          // ParseJob names the bare field; name it with its section.
          std::string msg(st.message());
          const std::string bare = Cat(Where(source_, node.Mark()), ": ", key, ": ");
          if (msg.rfind(bare, 0) == 0)
            msg = Cat(Where(source_, node.Mark()), ": ", field, ": ", msg.substr(bare.size()));
          return absl::InvalidArgumentError(msg);
        }
      }
      axes->push_back(std::move(axis));
    }
    return absl::OkStatus();
  }

  absl::Status ReadSeeds(const YAML::Node& v, const std::string& field, bool alice,
                         std::vector<std::pair<json, YAML::Node>>* seeds) {
    auto valid = [](const json& j) {
      return j.is_number_integer() && j.get<int64_t>() >= 0 && j.get<int64_t>() <= (int64_t{1} << 53);
    };
    if (v.IsScalar()) {
      const json n = ScalarToJson(v);
      const int64_t lo = alice ? 1 : 0;
      if (!n.is_number_integer() || n.get<int64_t>() < lo || n.get<int64_t>() > 100000) {
        return Fail(source_, v, field,
                    Cat("expected a count in [", lo, ", 100000]", alice ? " or a list of seeds" : ""));
      }
      for (int64_t s = 1; s <= n.get<int64_t>(); ++s) seeds->emplace_back(json(s), v);
      return absl::OkStatus();
    }
    if (!alice || !v.IsSequence() || v.size() == 0) {
      return Fail(source_, v, field,
                  alice ? "expected a count or a non-empty list of seeds" : "expected a count");
    }
    std::set<int64_t> seen;
    for (const auto& e : v) {
      const json s = e.IsScalar() ? ScalarToJson(e) : json();
      if (!valid(s)) return Fail(source_, e, field, "seeds are integers in [0, 2^53]");
      if (!seen.insert(s.get<int64_t>()).second)
        return Fail(source_, e, field, Cat("seed ", s.dump(), " repeated"));
      seeds->emplace_back(s, e);
    }
    return absl::OkStatus();
  }

  // The Cartesian product of the axes, in the order they appear (last varies fastest).
  static std::vector<json> Grid(const std::vector<Axis>& axes) {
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

  std::string_view source_;
  const std::map<std::string, std::string>& files_;
  const SweepLimits& limits_;
  std::string game_;
  std::string map_;
  json uniform_;
};

}  // namespace

absl::StatusOr<SweepPlan> ExpandSweep(std::string_view yaml, std::string_view source,
                                      const std::map<std::string, std::string>& files,
                                      const SweepLimits& limits) {
  if (yaml.size() > limits.max_yaml_bytes) {
    return absl::InvalidArgumentError(Cat(source, ": sweep file is ", yaml.size(),
                                          " bytes, more than the limit of ", limits.max_yaml_bytes));
  }
  // Names and values from the sweep and its map files are stored and sent back as text:
  // they must be UTF-8.
  auto utf8 = [](std::string_view name, std::string_view text) {
    const size_t ok = Utf8ValidPrefix(text);
    if (ok == text.size()) return absl::OkStatus();
    return absl::InvalidArgumentError(Cat(name, ":", LineColumn(text, ok), ": not UTF-8 text"));
  };
  if (auto st = utf8(source, yaml); !st.ok()) return st;
  for (const auto& [path, text] : files) {
    if (auto st = utf8(path, text); !st.ok()) return st;
  }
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
