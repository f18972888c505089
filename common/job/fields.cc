#include "common/job/fields.h"

#include <cmath>

#include "common/base/strings.h"

namespace tells {
namespace {

using json = nlohmann::json;

constexpr std::array<std::string_view, 3> kRoles = {"alice", "bob", "observer"};
constexpr std::array<std::string_view, 3> kRegularizers = {"none", "action", "state"};
constexpr std::array<std::string_view, 2> kBasePolicies = {"prior", "posterior"};
constexpr double kMaxSeed = 9007199254740992.0;  // 2^53: every seed is exact in a double

// clang-format off
constexpr FieldSpec kTable[] = {
  {Field::kRole, "role", true, true, true, FieldType::kChoice, Normal::kAlways, false,
   0, 1, false, true, 0, 0, false, kRoles,
   "what the job does: train alice (knows the goal) or bob (does not, and watches a frozen alice), or read a frozen alice as an ideal observer"},
  {Field::kGame, "game", true, true, true, FieldType::kText, Normal::kAlways, false,
   0, 0, false, true, 0, 0, false, {},
   "nav5x5, keydoor, or the path of a map file (relative to the job or sweep file)"},
  {Field::kMap, "map", true, true, true, FieldType::kText, Normal::kWhenCustom, false,
   0, 0, false, false, 0, 0, false, {},
   "the map's text; filled in from a map file, so that a job is self-contained"},
  {Field::kSeed, "seed", true, true, true, FieldType::kInteger, Normal::kAlways, false,
   0, 0, false, false, 0, kMaxSeed, false, {},
   "seeds every random stream of the job (a sweep sets it from seeds: or per_alice:)"},
  {Field::kRegularizer, "regularizer", true, false, false, FieldType::kChoice, Normal::kAlways, true,
   1, 0, false, false, 0, 0, false, kRegularizers,
   "the information term: none, action (I(A;G|S), Algorithm 1) or state (I(S;G), Algorithm 2)"},
  {Field::kBeta, "beta", true, false, false, FieldType::kNumber, Normal::kAlways, true,
   0, 0, false, false, -100, 100, false, {},
   "weight of the information term, per bit: > 0 shares the goal, < 0 hides it"},
  {Field::kAlicePolicyDigest, "alice_policy_digest", false, true, true, FieldType::kText, Normal::kDerived, false,
   0, 0, false, false, 0, 0, false, {},
   "SHA-256 of the Alice policy's pi array: how a Bob's (or an observer's) key depends on his Alice"},
  {Field::kSteps, "steps", true, true, false, FieldType::kInteger, Normal::kAlways, true,
   100000, 200000, false, false, 1, 1e9, false, {},
   "training budget in environment steps (the last episode may run past it)"},
  {Field::kMaxEpisodeSteps, "max_episode_steps", true, true, true, FieldType::kInteger, Normal::kAlways, true,
   0, 0, true, false, 1, 10000, false, {},
   "episode cap, without bootstrapping"},
  {Field::kLr, "lr", true, true, false, FieldType::kNumber, Normal::kAlways, true,
   2.5e-2, 5e-5, false, false, 0, 10, true, {},
   "Adam's learning rate"},
  {Field::kAdamBeta1, "adam_beta1", true, true, false, FieldType::kNumber, Normal::kAlways, true,
   0.9, 0.9, false, false, 0, 0.999999, false, {},
   "Adam's first-moment decay"},
  {Field::kAdamBeta2, "adam_beta2", true, true, false, FieldType::kNumber, Normal::kAlways, true,
   0.999, 0.999, false, false, 0, 0.999999, false, {},
   "Adam's second-moment decay"},
  {Field::kAdamEps, "adam_eps", true, true, false, FieldType::kNumber, Normal::kAlways, true,
   1e-8, 1e-8, false, false, 0, 1, true, {},
   "Adam's epsilon (outside the square root, as TensorFlow's)"},
  {Field::kGamma, "gamma", true, true, true, FieldType::kNumber, Normal::kAlways, true,
   0.8, 0.8, false, false, 0, 1, false, {},
   "discount of the returns (an observer's: of its reference Bobs' action values)"},
  {Field::kValueWeight, "value_weight", true, true, false, FieldType::kNumber, Normal::kAlways, true,
   0.5, 0.5, false, false, 0, 100, false, {},
   "weight of the value loss value_weight * (V - R)^2"},
  {Field::kEntropyStart, "entropy_start", true, true, false, FieldType::kNumber, Normal::kAlways, true,
   0.5, 0.5, false, false, 0, 10, true, {},
   "entropy bonus (nats) at the start, annealed log-linearly to entropy_end over the budget"},
  {Field::kEntropyEnd, "entropy_end", true, true, false, FieldType::kNumber, Normal::kAlways, true,
   0.005, 0.01, false, false, 0, 10, true, {},
   "entropy bonus at the end of the budget"},
  {Field::kInitStd, "init_std", true, false, false, FieldType::kNumber, Normal::kAlways, true,
   0.1, 0, false, false, 0, 10, false, {},
   "standard deviation of the initial logits and values"},
  {Field::kInfoInReturn, "info_in_return", true, false, false, FieldType::kBool, Normal::kAlways, true,
   1, 0, false, false, 0, 1, false, {},
   "add the information bonus to the reward (Algorithm 1 as written); false: the local gradient only"},
  {Field::kIwClip, "iw_clip", true, false, false, FieldType::kNumber, Normal::kAlways, true,
   10, 0, false, false, 1, 1e6, false, {},
   "bound on the state regulariser's importance-weight product"},
  {Field::kBasePolicy, "base_policy", true, false, false, FieldType::kChoice, Normal::kUnlessDefault, true,
   0, 0, false, false, 0, 0, false, kBasePolicies,
   "what the action information is measured against: prior (the paper's sum_g rho_g pi_g) or posterior"},
  {Field::kHidden, "hidden", false, true, false, FieldType::kInteger, Normal::kAlways, true,
   0, 128, false, false, 1, 4096, false, {},
   "units of Bob's dense layer"},
  {Field::kEvalEpisodes, "eval_episodes", false, true, true, FieldType::kInteger, Normal::kAlways, true,
   0, 10000, false, false, 1, 1e7, false, {},
   "fresh joint episodes Bob's metrics (an observer's: its readings and its reference Bobs) are measured on"},
  {Field::kAlicePolicy, "alice_policy", false, true, true, FieldType::kPolicy, Normal::kNever, false,
   0, 0, false, false, 0, 0, false, {},
   "the frozen Alice: her result's policy object ({\"pi\": [[[p(a|s,g)]]]}) or the whole result"},
  {Field::kAlicePolicyFile, "alice_policy_file", false, true, true, FieldType::kText, Normal::kNever, false,
   0, 0, false, false, 0, 0, false, {},
   "instead of alice_policy: a file holding her result or policy"},
};
// clang-format on

constexpr bool TableIsInFieldOrder() {
  for (int i = 0; i < kNumFields; ++i) {
    if (static_cast<int>(kTable[i].field) != i) return false;
  }
  return sizeof(kTable) / sizeof(kTable[0]) == kNumFields;
}
static_assert(TableIsInFieldOrder(), "kTable must list every Field once, in order");

std::string JsonTypeName(const json& v) {
  if (v.is_number_integer() || v.is_number_unsigned()) return "integer";
  if (v.is_number_float()) return "number";
  return v.type_name();
}

// "a, b or c"
std::string Alternatives(std::span<const std::string_view> names) {
  std::string out;
  for (size_t i = 0; i < names.size(); ++i) {
    if (i > 0) out += i + 1 == names.size() ? " or " : ", ";
    out += names[i];
  }
  return out;
}

absl::Status OutOfRange(const FieldSpec& f, const std::string& got) {
  return absl::InvalidArgumentError(Cat("must be in ", RangeText(f), ", got ", got));
}

absl::StatusOr<double> ReadInteger(const FieldSpec& f, const json& v) {
  const auto lo = static_cast<int64_t>(f.lo);
  const auto hi = static_cast<int64_t>(f.hi);
  int64_t n = 0;
  if (v.is_number_unsigned()) {
    const auto u = v.get<uint64_t>();
    if (u > static_cast<uint64_t>(hi)) return OutOfRange(f, Cat(u));
    n = static_cast<int64_t>(u);
  } else if (v.is_number_integer()) {
    n = v.get<int64_t>();
  } else if (v.is_number_float() && std::isfinite(v.get<double>()) &&
             std::floor(v.get<double>()) == v.get<double>() && std::fabs(v.get<double>()) < 9e15) {
    n = static_cast<int64_t>(v.get<double>());
  } else {
    return absl::InvalidArgumentError(
        Cat("expected an integer, got ", v.is_number() ? v.dump() : JsonTypeName(v)));
  }
  if (n < lo || n > hi) return OutOfRange(f, Cat(n));
  return static_cast<double>(n);
}

absl::StatusOr<double> ReadNumber(const FieldSpec& f, const json& v) {
  if (!v.is_number()) return absl::InvalidArgumentError(Cat("expected a number, got ", JsonTypeName(v)));
  const auto x = v.get<double>();
  if (!std::isfinite(x)) return absl::InvalidArgumentError("must be a finite number");
  if (x < f.lo || x > f.hi || (f.lo_open && x == f.lo)) return OutOfRange(f, FormatNumber(x));
  return x;
}

}  // namespace

std::span<const FieldSpec> JobFields() { return kTable; }
const FieldSpec& FieldOf(Field f) { return kTable[static_cast<int>(f)]; }

const FieldSpec* FindField(std::string_view name) {
  for (const FieldSpec& f : kTable) {
    if (f.name == name) return &f;
  }
  return nullptr;
}

absl::StatusOr<double> ReadFieldValue(const FieldSpec& f, const json& v) {
  switch (f.type) {
    case FieldType::kInteger:
      return ReadInteger(f, v);
    case FieldType::kNumber:
      return ReadNumber(f, v);
    case FieldType::kBool:
      if (!v.is_boolean())
        return absl::InvalidArgumentError(Cat("expected true or false, got ", JsonTypeName(v)));
      return v.get<bool>() ? 1.0 : 0.0;
    case FieldType::kChoice: {
      if (!v.is_string()) return absl::InvalidArgumentError(Cat("expected a string, got ", JsonTypeName(v)));
      const auto& name = v.get_ref<const std::string&>();
      for (size_t i = 0; i < f.choices.size(); ++i) {
        if (f.choices[i] == name) return static_cast<double>(i);
      }
      return absl::InvalidArgumentError(Cat("expected ", Alternatives(f.choices), ", got \"", name, "\""));
    }
    case FieldType::kText:
    case FieldType::kPolicy:
      break;
  }
  return absl::InternalError(Cat(f.name, " has no value of this kind"));
}

nlohmann::ordered_json FieldJson(const FieldSpec& f, double value) {
  switch (f.type) {
    case FieldType::kInteger:
      return static_cast<int64_t>(value);
    case FieldType::kBool:
      return value != 0.0;
    case FieldType::kChoice:
      return std::string(f.choices[static_cast<size_t>(value)]);
    default:
      return value;
  }
}

std::string DefaultText(const FieldSpec& f, Role role) {
  if (f.required) return "required";
  if (f.default_from_game) return "the game's (100 for both paper games)";
  const double d = DefaultValue(f, role);
  switch (f.type) {
    case FieldType::kInteger:
      return Cat(static_cast<int64_t>(d));
    case FieldType::kNumber:
      return ShortestNumber(d);
    case FieldType::kBool:
      return d != 0.0 ? "true" : "false";
    case FieldType::kChoice:
      return std::string(f.choices[static_cast<size_t>(d)]);
    default:
      return "";
  }
}

std::string RangeText(const FieldSpec& f) {
  switch (f.type) {
    case FieldType::kInteger:
      return Cat("[", static_cast<int64_t>(f.lo), ", ", static_cast<int64_t>(f.hi), "]");
    case FieldType::kNumber:
      return Cat(f.lo_open ? "(" : "[", FormatNumber(f.lo), ", ", FormatNumber(f.hi), "]");
    case FieldType::kChoice:
      return Alternatives(f.choices);
    case FieldType::kBool:
      return "true or false";
    default:
      return "";
  }
}

std::string_view TypeName(FieldType t) {
  switch (t) {
    case FieldType::kText:
      return "text";
    case FieldType::kChoice:
      return "choice";
    case FieldType::kInteger:
      return "integer";
    case FieldType::kNumber:
      return "number";
    case FieldType::kBool:
      return "boolean";
    case FieldType::kPolicy:
      return "policy";
  }
  return "";
}

std::vector<std::string> SweepFieldNames(Role role) {
  std::vector<std::string> out;
  for (const FieldSpec& f : kTable) {
    if (f.in_sweep && HasField(f, role)) out.emplace_back(f.name);
  }
  return out;
}

}  // namespace tells
