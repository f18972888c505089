#include "client/sweep_upload.h"

#include <yaml-cpp/yaml.h>

#include <filesystem>

#include "common/base/files.h"
#include "common/base/printable.h"
#include "common/base/strings.h"
#include "common/game/game.h"
#include "common/job/limits.h"

namespace tells {
namespace {

namespace fs = std::filesystem;

absl::Status MapError(const std::string& sweep_file, const std::string& game, std::string_view why) {
  return absl::InvalidArgumentError(Cat(sweep_file, ": game: '", Printable(game), "': ", why));
}

// Whether `path` is `folder` or inside it (both canonical).
bool Inside(const fs::path& path, const fs::path& folder) {
  auto p = path.begin();
  for (auto f = folder.begin(); f != folder.end(); ++f, ++p) {
    if (p == path.end() || *p != *f) return false;
  }
  return true;
}

}  // namespace

absl::StatusOr<std::string> ReadMapFile(const std::string& game, const std::string& sweep_file) {
  const fs::path rel(game);
  if (rel.is_absolute()) {
    return MapError(sweep_file, game, "a map file is named by a path relative to the sweep file's folder");
  }
  for (const auto& part : rel) {
    if (part == "..") {
      return MapError(sweep_file, game,
                      "'..' is not allowed: map files are read from the sweep file's folder and below");
    }
  }
  std::error_code ec;
  const fs::path folder = fs::canonical(fs::absolute(fs::path(sweep_file)).parent_path(), ec);
  const fs::path file = ec ? fs::path() : fs::canonical(folder / rel, ec);
  if (ec) return MapError(sweep_file, game, "no such map file beside the sweep file");
  // A symbolic link may still lead out of the folder.
  if (!Inside(file, folder)) return MapError(sweep_file, game, "leads outside the sweep file's folder");
  if (!fs::is_regular_file(file, ec)) return MapError(sweep_file, game, "not a regular file");
  const auto size = fs::file_size(file, ec);
  if (ec || size > kMaxMapBytes) {
    return MapError(sweep_file, game,
                    Cat("larger than the limit of ", kMaxMapBytes, " bytes for a map file"));
  }
  auto text = ReadFile(file, kMaxMapBytes);
  if (!text.ok()) return MapError(sweep_file, game, "cannot be read");
  return text;
}

absl::StatusOr<v1::SubmitRequest> SubmitRequestFor(const std::string& file, int priority,
                                                   const std::string& request_id) {
  // The size is checked before anything is read or sent.
  auto text = ReadFile(file, kMaxSweepBytes);
  if (!text.ok()) return text.status();
  v1::SubmitRequest req;
  req.set_source(file);
  req.set_priority(priority);
  req.set_request_id(request_id);
  std::vector<YAML::Node> docs;
  try {
    docs = YAML::LoadAll(*text);
  } catch (const YAML::Exception&) {
    // The coordinator reports syntax errors with their position.
  }
  for (const YAML::Node& root : docs) {
    if (!root.IsMap() || !root["game"] || !root["game"].IsScalar()) continue;
    const std::string game = root["game"].Scalar();
    if (Game::IsBuiltin(game) || req.files().contains(game)) continue;
    auto map = ReadMapFile(game, file);
    if (!map.ok()) return map.status();
    (*req.mutable_files())[game] = *std::move(map);
  }
  req.set_sweep_yaml(*std::move(text));
  return req;
}

}  // namespace tells
