// What `tells submit` sends: a sweep file's text and the map files its sweeps name, read
// only where a sweep file may point (the file could be someone else's): regular files
// under the sweep file's folder, named by relative paths without `..`, at most 64 kB.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "tells/v1/tells.pb.h"

namespace tells {

// The request for `file`: its text, the map files of all its documents, `priority` and
// `request_id`. Errors (InvalidArgument, NotFound) name the file and what is wrong.
absl::StatusOr<v1::SubmitRequest> SubmitRequestFor(const std::string& file, int priority,
                                                   const std::string& request_id);

// The text of the map file a sweep's `game:` names (`game`, as written), read by the
// rules above relative to the sweep file.
absl::StatusOr<std::string> ReadMapFile(const std::string& game, const std::string& sweep_file);

}  // namespace tells
