#include "server/checked_result.h"

#include "common/base/strings.h"
#include "common/job/result.h"

namespace tells {

absl::StatusOr<CheckedResult> CheckCompletedResult(v1::Result result, std::string_view claimed_key) {
  if (result.key() != claimed_key) return absl::InvalidArgumentError("result is for another key");
  if (auto st = CheckResult(result); !st.ok()) return st;
  CheckedResult out;
  out.key = std::move(*result.mutable_key());
  out.digest = std::move(*result.mutable_digest());
  for (const v1::Metric& m : result.metrics()) out.metrics.emplace(m.name(), m.value());
  v1::Curves curves;
  curves.mutable_curves()->Swap(result.mutable_curves());
  out.curves = curves.SerializeAsString();
  if (result.has_policy()) {
    out.policy_digest = result.policy().digest();
    out.policy = result.policy().SerializeAsString();
  }
  return out;
}

}  // namespace tells
