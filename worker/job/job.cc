#include "worker/job/job.h"

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "common/base/files.h"
#include "common/base/sha256.h"
#include "common/base/strings.h"

namespace tells {
namespace {

using json = nlohmann::json;
using ojson = nlohmann::ordered_json;

std::string TypeName(const json& v) {
  if (v.is_number_integer() || v.is_number_unsigned()) return "integer";
  if (v.is_number_float()) return "number";
  return v.type_name();
}

// Reads typed, range-checked fields from a job object; remembers the first error.
class FieldReader {
 public:
  FieldReader(const json& j, std::string_view source) : j_(j), source_(source) {}

  const absl::Status& status() const { return status_; }
  bool ok() const { return status_.ok(); }
  void Fail(std::string_view field, std::string_view why) {
    if (status_.ok()) status_ = absl::InvalidArgumentError(Cat(source_, ": ", field, ": ", why));
  }

  double Number(const char* name, double def, double lo, double hi, bool lo_open = false) {
    const auto it = j_.find(name);
    if (it == j_.end()) return def;
    if (!it->is_number()) {
      Fail(name, Cat("expected a number, got ", TypeName(*it)));
      return def;
    }
    const double v = it->get<double>();
    if (!std::isfinite(v)) {
      Fail(name, "must be a finite number");
    } else if (v < lo || v > hi || (lo_open && v == lo)) {
      Fail(name, Cat("must be in ", lo_open ? "(" : "[", FormatNumber(lo), ", ", FormatNumber(hi), "], got ",
                     FormatNumber(v)));
    }
    return v;
  }

  int64_t Integer(const char* name, int64_t def, int64_t lo, int64_t hi) {
    const auto it = j_.find(name);
    if (it == j_.end()) return def;
    int64_t v = def;
    if (it->is_number_unsigned()) {
      const uint64_t u = it->get<uint64_t>();
      if (u > static_cast<uint64_t>(hi)) {
        Fail(name, Cat("must be in [", lo, ", ", hi, "], got ", u));
        return def;
      }
      v = static_cast<int64_t>(u);
    } else if (it->is_number_integer()) {
      v = it->get<int64_t>();
    } else if (it->is_number_float() && std::isfinite(it->get<double>()) &&
               std::floor(it->get<double>()) == it->get<double>() && std::fabs(it->get<double>()) < 9e15) {
      v = static_cast<int64_t>(it->get<double>());
    } else {
      Fail(name, Cat("expected an integer, got ", it->is_number() ? it->dump() : TypeName(*it)));
      return def;
    }
    if (v < lo || v > hi) Fail(name, Cat("must be in [", lo, ", ", hi, "], got ", v));
    return v;
  }

  bool Bool(const char* name, bool def) {
    const auto it = j_.find(name);
    if (it == j_.end()) return def;
    if (!it->is_boolean()) {
      Fail(name, Cat("expected true or false, got ", TypeName(*it)));
      return def;
    }
    return it->get<bool>();
  }

  std::string String(const char* name, std::string def) {
    const auto it = j_.find(name);
    if (it == j_.end()) return def;
    if (!it->is_string()) {
      Fail(name, Cat("expected a string, got ", TypeName(*it)));
      return def;
    }
    return it->get<std::string>();
  }

 private:
  const json& j_;
  std::string_view source_;
  absl::Status status_;
};

const std::vector<std::string>& CommonFields() {
  static const std::vector<std::string> f = {
      "role",       "game",       "map",      "seed",  "steps",        "max_episode_steps", "lr",
      "adam_beta1", "adam_beta2", "adam_eps", "gamma", "value_weight", "entropy_start",     "entropy_end"};
  return f;
}
const std::vector<std::string>& AliceFields() {
  static const std::vector<std::string> f = {"regularizer",    "beta",    "init_std",
                                             "info_in_return", "iw_clip", "base_policy"};
  return f;
}
const std::vector<std::string>& BobFields() {
  static const std::vector<std::string> f = {"hidden", "eval_episodes", "alice_policy", "alice_policy_file"};
  return f;
}

absl::Status CheckKnownFields(const json& j, JobRole role, std::string_view source) {
  std::set<std::string> known(CommonFields().begin(), CommonFields().end());
  const auto& extra = role == JobRole::kAlice ? AliceFields() : BobFields();
  known.insert(extra.begin(), extra.end());
  for (const auto& [k, v] : j.items()) {
    if (!known.contains(k)) {
      return absl::InvalidArgumentError(
          Cat(source, ": ", k, ": unknown field for a ", role == JobRole::kAlice ? "alice" : "bob",
              " job (known: ", Join(std::vector<std::string>(known.begin(), known.end()), ", "), ")"));
    }
  }
  return absl::OkStatus();
}

// Loads the game: built-in name, embedded map text, or a map file.
absl::StatusOr<GamePtr> LoadGame(FieldReader& r, const json& j, std::string_view source,
                                 const std::filesystem::path& base_dir) {
  const std::string game = r.String("game", "");
  const std::string map = r.String("map", "");
  if (!r.ok()) return r.status();
  if (game.empty()) return absl::InvalidArgumentError(Cat(source, ": game: required"));
  if (j.contains("map")) {
    auto g = Game::FromMap(map, Cat(source, ": map"));
    if (!g.ok()) return g.status();
    return g;
  }
  if (Game::IsBuiltin(game)) return Game::Builtin(game);
  if (game.find('/') == std::string::npos && game.find('.') == std::string::npos) {
    return absl::InvalidArgumentError(Cat(source, ": game: unknown game '", game,
                                          "' (built-in: nav5x5, keydoor; or a path to a map file)"));
  }
  std::filesystem::path path(game);
  if (path.is_relative()) path = base_dir / path;
  auto text = ReadFile(path, 1 << 20);
  if (!text.ok()) {
    return absl::InvalidArgumentError(Cat(source, ": game: ", text.status().message()));
  }
  return Game::FromMap(*text, path.string());
}

absl::Status ParsePolicy(const json& policy, const Game& game, std::string_view source, JobSpec* spec) {
  auto fail = [&](std::string_view why) {
    return absl::InvalidArgumentError(Cat(source, ": alice_policy: ", why));
  };
  const json* pi = &policy;
  if (policy.is_object()) {
    if (policy.contains("policy")) return ParsePolicy(policy["policy"], game, source, spec);  // a result
    if (!policy.contains("pi")) return fail("object has no \"pi\"");
    pi = &policy["pi"];
  }
  const int G = game.num_goals();
  const int S = game.num_states();
  if (!pi->is_array() || static_cast<int>(pi->size()) != G) {
    return fail(Cat("pi must be an array of ", G, " goals (", game.name(), ")"));
  }
  spec->alice_pi.assign(static_cast<size_t>(G) * S * kNumActions, 0.0);
  for (int g = 0; g < G; ++g) {
    const json& rows = (*pi)[g];
    if (!rows.is_array() || static_cast<int>(rows.size()) != S) {
      return fail(Cat("pi[", g, "] must have ", S, " states, has ", rows.is_array() ? rows.size() : 0));
    }
    for (int s = 0; s < S; ++s) {
      const json& row = rows[s];
      if (!row.is_array() || row.size() != kNumActions) {
        return fail(Cat("pi[", g, "][", s, "] must have ", kNumActions, " action probabilities"));
      }
      double sum = 0.0;
      for (int a = 0; a < kNumActions; ++a) {
        if (!row[a].is_number() || !std::isfinite(row[a].get<double>()) || row[a].get<double>() < 0) {
          return fail(Cat("pi[", g, "][", s, "][", a, "] must be a probability"));
        }
        const double p = row[a].get<double>();
        spec->alice_pi[(g * S + s) * kNumActions + a] = p;
        sum += p;
      }
      if (std::fabs(sum - 1.0) > 1e-6) {
        return fail(Cat("pi[", g, "][", s, "] sums to ", FormatNumber(sum), ", not 1"));
      }
    }
  }
  spec->alice_policy_digest = PolicyDigest(pi->dump());
  return absl::OkStatus();
}

}  // namespace

std::string PolicyDigest(std::string_view pi_array_dump) { return Sha256Hex(pi_array_dump); }

nlohmann::ordered_json PolicyJson(const Game& game, const std::vector<double>& pi) {
  const int G = game.num_goals();
  const int S = game.num_states();
  ojson p = ojson::array();
  for (int g = 0; g < G; ++g) {
    ojson rows = ojson::array();
    for (int s = 0; s < S; ++s) {
      ojson row = ojson::array();
      for (int a = 0; a < kNumActions; ++a) row.push_back(pi[(g * S + s) * kNumActions + a]);
      rows.push_back(std::move(row));
    }
    p.push_back(std::move(rows));
  }
  ojson goals = ojson::array();
  for (int g = 0; g < G; ++g) goals.push_back(game.goal_cell(g));
  ojson out;
  out["game"] = game.name();
  out["width"] = game.width();
  out["height"] = game.height();
  out["holdings"] = game.num_holdings();
  out["goals"] = goals;
  out["actions"] = ojson::array({"up", "right", "down", "left", "stay"});
  out["digest"] = PolicyDigest(p.dump());
  out["pi"] = std::move(p);
  return out;
}

absl::StatusOr<JobSpec> ParseJob(const nlohmann::json& j, std::string_view source,
                                 const std::filesystem::path& base_dir) {
  if (!j.is_object()) {
    return absl::InvalidArgumentError(Cat(source, ": a job must be a JSON object"));
  }
  FieldReader r(j, source);
  JobSpec spec;
  const std::string role = r.String("role", "");
  if (!r.ok()) return r.status();
  if (role == "alice") {
    spec.role = JobRole::kAlice;
  } else if (role == "bob") {
    spec.role = JobRole::kBob;
  } else {
    return absl::InvalidArgumentError(
        Cat(source, ": role: expected \"alice\" or \"bob\", got \"", role, "\""));
  }
  if (auto st = CheckKnownFields(j, spec.role, source); !st.ok()) return st;
  auto game = LoadGame(r, j, source, base_dir);
  if (!game.ok()) return game.status();
  spec.game = *game;

  ojson& n = spec.normalized;
  n["role"] = role;
  n["game"] = spec.game->name();
  if (!Game::IsBuiltin(spec.game->name()) || j.contains("map") ||
      spec.game->map_text() != (*Game::Builtin(spec.game->name()))->map_text()) {
    n["map"] = spec.game->map_text();
  }
  const int64_t seed = r.Integer("seed", 0, 0, (int64_t{1} << 53));
  n["seed"] = seed;
  const bool alice = spec.role == JobRole::kAlice;
  const int64_t steps = r.Integer("steps", alice ? 100000 : 200000, 1, 1000000000);
  const int64_t cap = r.Integer("max_episode_steps", spec.game->max_steps(), 1, 10000);
  const double lr = r.Number("lr", alice ? 2.5e-2 : 5e-5, 0.0, 10.0, /*lo_open=*/true);
  const double b1 = r.Number("adam_beta1", 0.9, 0.0, 0.999999);
  const double b2 = r.Number("adam_beta2", 0.999, 0.0, 0.999999);
  const double eps = r.Number("adam_eps", 1e-8, 0.0, 1.0, true);
  const double gamma = r.Number("gamma", 0.8, 0.0, 1.0);
  const double vw = r.Number("value_weight", 0.5, 0.0, 100.0);
  const double e0 = r.Number("entropy_start", 0.5, 0.0, 10.0, true);
  const double e1 = r.Number("entropy_end", alice ? 0.005 : 0.01, 0.0, 10.0, true);
  // The hyper-parameters both roles share, onto either config.
  auto set_common = [&](auto& c) {
    c.seed = static_cast<uint64_t>(seed);
    c.steps = steps;
    c.max_episode_steps = static_cast<int>(cap);
    c.lr = lr;
    c.adam_beta1 = b1;
    c.adam_beta2 = b2;
    c.adam_eps = eps;
    c.gamma = gamma;
    c.value_weight = vw;
    c.entropy_start = e0;
    c.entropy_end = e1;
  };
  if (alice) {
    AliceConfig& c = spec.alice;
    const std::string reg = r.String("regularizer", "action");
    if (reg == "none") {
      c.regularizer = Regularizer::kNone;
    } else if (reg == "action") {
      c.regularizer = Regularizer::kAction;
    } else if (reg == "state") {
      c.regularizer = Regularizer::kState;
    } else if (r.ok()) {
      r.Fail("regularizer", Cat("expected none, action or state, got \"", reg, "\""));
    }
    c.beta = r.Number("beta", 0.0, -100.0, 100.0);
    c.init_std = r.Number("init_std", 0.1, 0.0, 10.0);
    c.info_in_return = r.Bool("info_in_return", true);
    c.iw_clip = r.Number("iw_clip", 10.0, 1.0, 1e6);
    const std::string base = r.String("base_policy", "prior");
    if (base == "posterior") {
      c.base_policy = BasePolicy::kPosterior;
    } else if (base != "prior" && r.ok()) {
      r.Fail("base_policy", Cat("expected prior or posterior, got \"", base, "\""));
    }
    set_common(c);
    if (!r.ok()) return r.status();
    n["regularizer"] = reg;
    n["beta"] = c.beta;
  } else {
    BobConfig& c = spec.bob;
    c.hidden = static_cast<int>(r.Integer("hidden", 128, 1, 4096));
    c.eval_episodes = static_cast<int>(r.Integer("eval_episodes", 10000, 1, 10000000));
    set_common(c);
    if (!r.ok()) return r.status();
    const bool inline_policy = j.contains("alice_policy");
    const bool file_policy = j.contains("alice_policy_file");
    if (inline_policy == file_policy) {
      return absl::InvalidArgumentError(
          Cat(source, ": alice_policy: a bob job needs exactly one of alice_policy and alice_policy_file"));
    }
    if (inline_policy) {
      if (auto st = ParsePolicy(j["alice_policy"], *spec.game, source, &spec); !st.ok()) return st;
    } else {
      const std::string file = r.String("alice_policy_file", "");
      if (!r.ok()) return r.status();
      std::filesystem::path path(file);
      if (path.is_relative()) path = base_dir / path;
      auto text = ReadFile(path, kMaxJobBytes);
      if (!text.ok()) {
        return absl::InvalidArgumentError(Cat(source, ": alice_policy_file: ", text.status().message()));
      }
      json policy = json::parse(*text, nullptr, /*allow_exceptions=*/false);
      if (policy.is_discarded()) {
        return absl::InvalidArgumentError(
            Cat(source, ": alice_policy_file: ", path.string(), " is not valid JSON"));
      }
      if (auto st = ParsePolicy(policy, *spec.game, source, &spec); !st.ok()) return st;
    }
    n["alice_policy_digest"] = spec.alice_policy_digest;
  }
  n["steps"] = steps;
  n["max_episode_steps"] = cap;
  n["lr"] = lr;
  n["adam_beta1"] = b1;
  n["adam_beta2"] = b2;
  n["adam_eps"] = eps;
  n["gamma"] = gamma;
  n["value_weight"] = vw;
  n["entropy_start"] = e0;
  n["entropy_end"] = e1;
  if (alice) {
    n["init_std"] = spec.alice.init_std;
    n["info_in_return"] = spec.alice.info_in_return;
    n["iw_clip"] = spec.alice.iw_clip;
    // Only when not the paper's: the jobs that existed before the option keep their keys.
    if (spec.alice.base_policy == BasePolicy::kPosterior) n["base_policy"] = "posterior";
  } else {
    n["hidden"] = spec.bob.hidden;
    n["eval_episodes"] = spec.bob.eval_episodes;
  }
  spec.key = JobKey(n);
  return spec;
}

std::string JobKey(const ojson& normalized) {
  return Sha256Hex(Cat(kTrainingVersion, "\n", normalized.dump()));
}

absl::StatusOr<JobSpec> ParseJobText(std::string_view text, std::string_view source,
                                     const std::filesystem::path& base_dir) {
  if (text.size() > kMaxJobBytes) {
    return absl::InvalidArgumentError(
        Cat(source, ": job is ", text.size(), " bytes, limit is ", kMaxJobBytes));
  }
  json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    // Re-parse with exceptions only to get the position of the error.
    try {
      const json again = json::parse(text);
    } catch (const json::exception& e) {  // a syntax error, or a number past a double's range
      return absl::InvalidArgumentError(Cat(source, ": not valid JSON: ", e.what()));
    }
    return absl::InvalidArgumentError(Cat(source, ": not valid JSON"));
  }
  return ParseJob(j, source, base_dir);
}

absl::StatusOr<JobSpec> ParseJobFile(const std::filesystem::path& path) {
  auto text = ReadFile(path, kMaxJobBytes);
  if (!text.ok()) return text.status();
  return ParseJobText(*text, path.string(), path.parent_path());
}

}  // namespace tells
