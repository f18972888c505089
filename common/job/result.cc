#include "common/job/result.h"

#include <charconv>
#include <cmath>
#include <set>

#include "common/base/sha256.h"
#include "common/base/strings.h"
#include "common/base/version.h"
#include "common/job/metrics.h"

namespace tells {
namespace {

using ojson = nlohmann::ordered_json;

absl::Status Invalid(const std::string& what) { return absl::InvalidArgumentError(what); }

absl::Status CheckMetrics(const v1::Result& r) {
  std::set<std::string_view> names;
  for (const v1::Metric& m : r.metrics()) {
    if (m.name().empty() || !names.insert(m.name()).second) {
      return Invalid(Cat("metric '", m.name(), "' is unnamed or named twice"));
    }
    if (auto st = CheckMetric(m.name(), m.value()); !st.ok()) return st;
  }
  return absl::OkStatus();
}

absl::Status CheckCurves(const v1::Result& r) {
  std::set<std::string_view> names;
  for (const v1::Curve& c : r.curves()) {
    if (c.name().empty() || !names.insert(c.name()).second) {
      return Invalid(Cat("curve '", c.name(), "' is unnamed or named twice"));
    }
    if (c.values_size() != r.curves(0).values_size() || c.values_size() > kMaxCurveLength) {
      return Invalid(Cat("curve ", c.name(), " has ", c.values_size(),
                         " points; every curve has as many as the first (", r.curves(0).values_size(),
                         "), at most ", kMaxCurveLength));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckPolicy(const v1::Policy& p) {
  const int64_t states = int64_t{p.width()} * p.height() * p.holdings();
  if (p.width() < 1 || p.height() < 1 || p.holdings() < 1 || p.goals_size() < 2 ||
      p.goals_size() > kMaxGoals || states > 32 * 32 * (kMaxGoals + 2)) {
    return Invalid("policy: dimensions out of range");
  }
  if (static_cast<int64_t>(p.pi_size()) != p.goals_size() * states * kNumActions) {
    return Invalid(Cat("policy: pi has ", p.pi_size(), " probabilities, its dimensions say ",
                       p.goals_size() * states * kNumActions));
  }
  for (int64_t row = 0; row < p.goals_size() * states; ++row) {
    double sum = 0.0;
    for (int a = 0; a < kNumActions; ++a) {
      const double v = p.pi(static_cast<int>(row * kNumActions + a));
      if (!std::isfinite(v) || v < 0) return Invalid("policy: pi holds a value that is not a probability");
      sum += v;
    }
    if (std::fabs(sum - 1.0) > 1e-6) return Invalid("policy: a row of pi does not sum to 1");
  }
  if (p.digest().size() != 64) return Invalid("policy: digest is not a SHA-256");
  return absl::OkStatus();
}

// A float as the double of its shortest decimal form, so that JSON shows "0.1" for 0.1f.
double ShortestOfFloat(float v) {
  if (!std::isfinite(v)) return v;
  char buf[32];
  const auto end = std::to_chars(buf, buf + sizeof buf, v).ptr;
  double out = v;
  std::from_chars(buf, end, out);
  return out;
}

}  // namespace

std::string ResultDigest(const v1::Result& result) {
  if (result.digest().empty()) return Sha256Hex(result.SerializeAsString());
  v1::Result copy = result;
  copy.clear_digest();
  return Sha256Hex(copy.SerializeAsString());
}

void SignResult(v1::Result* result) {
  result->clear_digest();
  result->set_digest(Sha256Hex(result->SerializeAsString()));
}

absl::Status CheckResult(const v1::Result& r) {
  if (Sha256Hex(Cat(kTrainingVersion, "\n", r.job_json())) != r.key()) {
    return Invalid("key is not that of the result's job (another job's, or another training version's)");
  }
  if (auto st = CheckMetrics(r); !st.ok()) return st;
  if (auto st = CheckCurves(r); !st.ok()) return st;
  if (r.has_policy()) {
    if (auto st = CheckPolicy(r.policy()); !st.ok()) return st;
  }
  if (ResultDigest(r) != r.digest()) return absl::DataLossError("digest does not match the content");
  return absl::OkStatus();
}

v1::Policy PolicyMessage(const Game& game, const std::vector<double>& pi) {
  v1::Policy p;
  p.set_game(game.name());
  p.set_width(game.width());
  p.set_height(game.height());
  p.set_holdings(game.num_holdings());
  for (int g = 0; g < game.num_goals(); ++g) p.add_goals(game.goal_cell(g));
  p.mutable_pi()->Assign(pi.begin(), pi.end());
  p.set_digest(PolicyDigest(pi, game.num_goals(), game.num_states()));
  return p;
}

AlicePolicy PolicyOf(const v1::Policy& policy) {
  return AlicePolicy{std::vector<double>(policy.pi().begin(), policy.pi().end()), policy.digest()};
}

ojson CurvesJson(const google::protobuf::RepeatedPtrField<v1::Curve>& curves) {
  ojson out = ojson::object();
  for (const v1::Curve& c : curves) {
    ojson series = ojson::array();
    for (float v : c.values()) series.push_back(ShortestOfFloat(v));
    out[c.name()] = std::move(series);
  }
  return out;
}

ojson PolicyJson(const v1::Policy& p) {
  const int states = p.width() * p.height() * p.holdings();
  ojson pi = ojson::array();
  for (int g = 0; g < p.goals_size(); ++g) {
    ojson rows = ojson::array();
    for (int s = 0; s < states; ++s) {
      ojson row = ojson::array();
      for (int a = 0; a < kNumActions; ++a) row.push_back(p.pi((g * states + s) * kNumActions + a));
      rows.push_back(std::move(row));
    }
    pi.push_back(std::move(rows));
  }
  ojson out;
  out["game"] = p.game();
  out["width"] = p.width();
  out["height"] = p.height();
  out["holdings"] = p.holdings();
  out["goals"] = ojson(std::vector<int>(p.goals().begin(), p.goals().end()));
  out["actions"] = ojson::array({"up", "right", "down", "left", "stay"});
  out["digest"] = p.digest();
  out["pi"] = std::move(pi);
  return out;
}

ojson ResultJson(const v1::Result& r) {
  ojson out;
  out["job"] = ojson::parse(r.job_json(), nullptr, /*allow_exceptions=*/false);
  out["key"] = r.key();
  ojson metrics = ojson::object();
  for (const v1::Metric& m : r.metrics()) metrics[m.name()] = m.value();
  out["metrics"] = std::move(metrics);
  out["curves"] = CurvesJson(r.curves());
  if (r.has_policy()) out["policy"] = PolicyJson(r.policy());
  out["digest"] = r.digest();
  return out;
}

}  // namespace tells
