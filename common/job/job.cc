#include "common/job/job.h"

#include <algorithm>

#include "common/base/files.h"
#include "common/base/sha256.h"
#include "common/base/status.h"
#include "common/base/strings.h"
#include "common/base/version.h"

namespace tells {
namespace {

using json = nlohmann::json;
using ojson = nlohmann::ordered_json;

absl::Status Invalid(std::string_view source, std::string_view field, std::string_view why) {
  return absl::InvalidArgumentError(Cat(source, ": ", field, ": ", why));
}

absl::Status CheckKnownFields(const json& j, Role role, std::string_view source) {
  auto accepted = [role](const FieldSpec* f) {
    return f != nullptr && HasField(*f, role) && f->normal != Normal::kDerived;
  };
  for (const auto& [k, v] : j.items()) {
    if (accepted(FindField(k))) continue;
    std::vector<std::string> known;
    for (const FieldSpec& f : JobFields()) {
      if (accepted(&f)) known.emplace_back(f.name);
    }
    std::sort(known.begin(), known.end());
    return Invalid(source, k,
                   Cat("unknown field for a ", RoleName(role), " job (known: ", Join(known, ", "), ")"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> TextField(const json& j, std::string_view name, std::string_view source) {
  const auto it = j.find(name);
  if (it == j.end()) return std::string();
  if (!it->is_string()) return Invalid(source, name, Cat("expected a string, got ", it->type_name()));
  return it->get<std::string>();
}

// The game: built-in name, embedded map text, or a map file.
absl::StatusOr<GamePtr> LoadGame(const json& j, std::string_view source,
                                 const std::filesystem::path& base_dir) {
  ASSIGN_OR_RETURN(const std::string game, TextField(j, "game", source));
  ASSIGN_OR_RETURN(const std::string map, TextField(j, "map", source));
  if (game.empty()) return Invalid(source, "game", "required");
  if (j.contains("map")) return Game::FromMap(map, Cat(source, ": map"));
  if (Game::IsBuiltin(game)) return Game::Builtin(game);
  if (game.find('/') == std::string::npos && game.find('.') == std::string::npos) {
    return Invalid(source, "game",
                   Cat("unknown game '", game, "' (built-in: nav5x5, keydoor; or a path to a map file)"));
  }
  std::filesystem::path path(game);
  if (path.is_relative()) path = base_dir / path;
  auto text = ReadFile(path, kMaxMapBytes);
  if (!text.ok()) return Invalid(source, "game", MessageOf(text.status()));
  return Game::FromMap(*text, path.string());
}

// Whether the normalised job must carry the map text: any game but a built-in one as built in.
bool IsCustomGame(const json& j, const Game& game) {
  return !Game::IsBuiltin(game.name()) || j.contains("map") ||
         game.map_text() != (*Game::Builtin(game.name()))->map_text();
}

// Every numeric field of the role, from the job or its default; the first error wins.
absl::Status ReadValues(const json& j, std::string_view source, JobSpec* spec) {
  for (const FieldSpec& f : JobFields()) {
    if (!HasField(f, spec->role) || f.type == FieldType::kText || f.type == FieldType::kPolicy) continue;
    double& value = spec->values[static_cast<int>(f.field)];
    const auto it = j.find(f.name);
    if (it == j.end()) {
      value = f.default_from_game ? spec->game->max_steps() : DefaultValue(f, spec->role);
      continue;
    }
    auto read = ReadFieldValue(f, *it);
    if (!read.ok()) return Invalid(source, f.name, MessageOf(read.status()));
    value = *read;
  }
  return absl::OkStatus();
}

absl::Status ReadAlicePolicy(const json& j, std::string_view source, const std::filesystem::path& base_dir,
                             const AlicePolicy* given, JobSpec* spec) {
  const bool inline_policy = j.contains("alice_policy");
  const bool file_policy = j.contains("alice_policy_file");
  if (given != nullptr) {
    if (inline_policy || file_policy) {
      return Invalid(
          source, inline_policy ? "alice_policy" : "alice_policy_file",
          Cat("this ", RoleName(spec->role), " is given its Alice's policy; the job must not carry one"));
    }
    if (auto st = CheckPolicyShape(given->pi, *spec->game); !st.ok())
      return Invalid(source, "alice_policy", MessageOf(st));
    spec->alice_policy = *given;
    return absl::OkStatus();
  }
  if (inline_policy == file_policy) {
    return Invalid(
        source, "alice_policy",
        Cat("a ", RoleName(spec->role), " job needs exactly one of alice_policy and alice_policy_file"));
  }
  json from_file;
  if (file_policy) {
    ASSIGN_OR_RETURN(const std::string file, TextField(j, "alice_policy_file", source));
    std::filesystem::path path(file);
    if (path.is_relative()) path = base_dir / path;
    auto text = ReadFile(path, kMaxJobBytes);
    if (!text.ok()) return Invalid(source, "alice_policy_file", MessageOf(text.status()));
    from_file = json::parse(*text, nullptr, /*allow_exceptions=*/false);
    if (from_file.is_discarded())
      return Invalid(source, "alice_policy_file", Cat(path.string(), " is not valid JSON"));
  }
  auto policy = ParsePolicyJson(file_policy ? from_file : j["alice_policy"], *spec->game);
  if (!policy.ok()) return Invalid(source, "alice_policy", MessageOf(policy.status()));
  spec->alice_policy = *std::move(policy);
  return absl::OkStatus();
}

// The job with every field of its role, in the schema's order.
ojson Normalize(const json& j, const JobSpec& spec) {
  ojson n;
  for (const FieldSpec& f : JobFields()) {
    if (!HasField(f, spec.role)) continue;
    const double value = spec.Number(f.field);
    switch (f.field) {
      case Field::kGame:
        n[f.name] = spec.game->name();
        continue;
      case Field::kMap:
        if (IsCustomGame(j, *spec.game)) n[f.name] = spec.game->map_text();
        continue;
      case Field::kAlicePolicyDigest:
        n[f.name] = spec.alice_policy.digest;
        continue;
      default:
        break;
    }
    if (f.normal == Normal::kAlways ||
        (f.normal == Normal::kUnlessDefault && value != DefaultValue(f, spec.role))) {
      n[f.name] = FieldJson(f, value);
    }
  }
  return n;
}

}  // namespace

std::string_view JobSpec::Choice(Field f) const {
  return FieldOf(f).choices[static_cast<size_t>(values[static_cast<int>(f)])];
}

std::string JobKey(const ojson& normalized) {
  return Sha256Hex(Cat(kTrainingVersion, "\n", normalized.dump()));
}

absl::StatusOr<JobSpec> ParseJob(const json& j, std::string_view source,
                                 const std::filesystem::path& base_dir, const AlicePolicy* policy) {
  if (!j.is_object()) return absl::InvalidArgumentError(Cat(source, ": a job must be a JSON object"));
  JobSpec spec;
  const FieldSpec& role = FieldOf(Field::kRole);
  if (!j.contains(role.name)) return Invalid(source, role.name, "required");
  auto r = ReadFieldValue(role, j[role.name]);
  if (!r.ok()) return Invalid(source, role.name, MessageOf(r.status()));
  spec.role = static_cast<Role>(static_cast<int>(*r));
  spec.values[static_cast<int>(Field::kRole)] = *r;
  RETURN_IF_ERROR(CheckKnownFields(j, spec.role, source));
  ASSIGN_OR_RETURN(spec.game, LoadGame(j, source, base_dir));
  RETURN_IF_ERROR(ReadValues(j, source, &spec));
  if (spec.role != Role::kAlice) RETURN_IF_ERROR(ReadAlicePolicy(j, source, base_dir, policy, &spec));
  spec.normalized = Normalize(j, spec);
  spec.key = JobKey(spec.normalized);
  return spec;
}

absl::StatusOr<JobSpec> ParseJobText(std::string_view text, std::string_view source,
                                     const std::filesystem::path& base_dir, const AlicePolicy* policy) {
  if (text.size() > kMaxJobBytes) {
    return absl::InvalidArgumentError(
        Cat(source, ": job is ", text.size(), " bytes, limit is ", kMaxJobBytes));
  }
  json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    // Parsed again with exceptions only to say where the error is.
    try {
      const json again = json::parse(text);
    } catch (const json::exception& e) {  // a syntax error, or a number past a double's range
      return absl::InvalidArgumentError(Cat(source, ": not valid JSON: ", e.what()));
    }
    return absl::InvalidArgumentError(Cat(source, ": not valid JSON"));
  }
  return ParseJob(j, source, base_dir, policy);
}

absl::StatusOr<JobSpec> ParseJobFile(const std::filesystem::path& path) {
  ASSIGN_OR_RETURN(const std::string text, ReadFile(path, kMaxJobBytes));
  return ParseJobText(text, path.string(), path.parent_path());
}

}  // namespace tells
