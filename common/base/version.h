// What a build is: the release, the training code's version and the commit.
#pragma once

#include <string>
#include <string_view>

namespace tells {

// Version of the training code; part of every job key. Bump it whenever a change to the
// training library can change a result for the same job.
inline constexpr std::string_view kTrainingVersion = "tells-train/3";

// The project's release (CMake's project version).
std::string_view Release();
// The commit the build was configured from ("unknown" outside a git checkout).
std::string_view Commit();
// What `--version` prints: "PROGRAM RELEASE (training tells-train/3, commit ABC)".
std::string VersionText(std::string_view program);

}  // namespace tells
