#include "common/base/version.h"

#include "common/base/build_info.h"
#include "common/base/strings.h"

namespace tells {

std::string_view Release() { return kBuildRelease; }
std::string_view Commit() { return kBuildCommit; }

std::string VersionText(std::string_view program) {
  return Cat(program, " ", Release(), " (training ", kTrainingVersion, ", commit ", Commit(), ")");
}

}  // namespace tells
