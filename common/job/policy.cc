#include "common/job/policy.h"

#include <cmath>

#include "common/base/sha256.h"
#include "common/base/strings.h"

namespace tells {
namespace {

using json = nlohmann::json;

absl::Status CheckRow(const double* row, int g, int s) {
  double sum = 0.0;
  for (int a = 0; a < kNumActions; ++a) {
    if (!std::isfinite(row[a]) || row[a] < 0) {
      return absl::InvalidArgumentError(Cat("pi[", g, "][", s, "][", a, "] must be a probability"));
    }
    sum += row[a];
  }
  if (std::fabs(sum - 1.0) > 1e-6) {
    return absl::InvalidArgumentError(Cat("pi[", g, "][", s, "] sums to ", FormatNumber(sum), ", not 1"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<AlicePolicy> ParsePolicyJson(const json& policy, const Game& game) {
  const json* pi = &policy;
  if (policy.is_object()) {
    if (policy.contains("policy")) return ParsePolicyJson(policy["policy"], game);  // a result
    if (!policy.contains("pi")) return absl::InvalidArgumentError("object has no \"pi\"");
    pi = &policy["pi"];
  }
  const int G = game.num_goals();
  const int S = game.num_states();
  if (!pi->is_array() || static_cast<int>(pi->size()) != G) {
    return absl::InvalidArgumentError(Cat("pi must be an array of ", G, " goals (", game.name(), ")"));
  }
  AlicePolicy out;
  out.pi.assign(static_cast<size_t>(G) * S * kNumActions, 0.0);
  for (int g = 0; g < G; ++g) {
    const json& rows = (*pi)[g];
    if (!rows.is_array() || static_cast<int>(rows.size()) != S) {
      return absl::InvalidArgumentError(
          Cat("pi[", g, "] must have ", S, " states, has ", rows.is_array() ? rows.size() : 0));
    }
    for (int s = 0; s < S; ++s) {
      const json& row = rows[s];
      if (!row.is_array() || row.size() != kNumActions) {
        return absl::InvalidArgumentError(
            Cat("pi[", g, "][", s, "] must have ", kNumActions, " action probabilities"));
      }
      double* p = &out.pi[(g * S + s) * kNumActions];
      for (int a = 0; a < kNumActions; ++a) {
        if (!row[a].is_number()) {
          return absl::InvalidArgumentError(Cat("pi[", g, "][", s, "][", a, "] must be a probability"));
        }
        p[a] = row[a].get<double>();
      }
      if (auto st = CheckRow(p, g, s); !st.ok()) return st;
    }
  }
  // The array as it was written: a hand-written policy with integer entries keeps the
  // digest (and so the Bob keys) it has always had.
  out.digest = Sha256Hex(pi->dump());
  return out;
}

absl::Status CheckPolicyShape(const std::vector<double>& pi, const Game& game) {
  const int G = game.num_goals();
  const int S = game.num_states();
  if (pi.size() != static_cast<size_t>(G) * S * kNumActions) {
    return absl::InvalidArgumentError(Cat("pi has ", pi.size(), " probabilities, ", game.name(), " needs ",
                                          static_cast<size_t>(G) * S * kNumActions));
  }
  for (int g = 0; g < G; ++g) {
    for (int s = 0; s < S; ++s) {
      if (auto st = CheckRow(&pi[(g * S + s) * kNumActions], g, s); !st.ok()) return st;
    }
  }
  return absl::OkStatus();
}

std::string PolicyDigest(const std::vector<double>& pi, int num_goals, int num_states) {
  // The text nlohmann writes for the nested arrays, number by number, without building them.
  std::string text;
  text.reserve(pi.size() * 8 + static_cast<size_t>(num_goals) * num_states * 3);
  text += '[';
  for (int g = 0; g < num_goals; ++g) {
    text += g ? ",[" : "[";
    for (int s = 0; s < num_states; ++s) {
      text += s ? ",[" : "[";
      for (int a = 0; a < kNumActions; ++a) {
        if (a) text += ',';
        text += json(pi[(g * num_states + s) * kNumActions + a]).dump();
      }
      text += ']';
    }
    text += ']';
  }
  text += ']';
  return Sha256Hex(text);
}

}  // namespace tells
