// Results as messages (proto/tells/v1/result.proto): their digest, the checks the
// coordinator makes before recording one, and the JSON forms people read
// (`tells-worker once`, `tells curves/policy --format json`).
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "common/game/game.h"
#include "common/job/policy.h"
#include "nlohmann/json.hpp"
#include "tells/v1/result.pb.h"

namespace tells {

// Curves longer than this are refused (they are thinned to 200 points).
inline constexpr int kMaxCurveLength = 2000;

// The SHA-256 of a result's canonical bytes: the message serialized with `digest` empty.
std::string ResultDigest(const v1::Result& result);
// Sets result->digest to ResultDigest(*result).
void SignResult(v1::Result* result);

// Whether a result is whole and says what it claims, without the job's game: the digest
// is of its content; its key is that of its job_json; metrics are named once, known and
// within their ranges (metrics.h);
// curves are named once, of equal lengths, at most kMaxCurveLength; a policy (an
// Alice's: whether the job's role wants one is the caller's to check) has the shape its
// dimensions say and rows that are distributions. The policy's digest is the worker's
// (PolicyMessage), covered by the result's: writing pi's JSON text again to check it
// would cost more than all the rest. Errors are InvalidArgument, DataLoss for a digest
// that does not match.
absl::Status CheckResult(const v1::Result& result);

// A policy as a message, and back.
v1::Policy PolicyMessage(const Game& game, const std::vector<double>& pi);
AlicePolicy PolicyOf(const v1::Policy& policy);

// JSON forms: the result {"job", "key", "metrics", "curves", "policy", "digest"}, a
// curves object {name: [values]}, and a policy object as PolicyJson writes it.
nlohmann::ordered_json ResultJson(const v1::Result& result);
nlohmann::ordered_json CurvesJson(const google::protobuf::RepeatedPtrField<v1::Curve>& curves);
nlohmann::ordered_json PolicyJson(const v1::Policy& policy);

}  // namespace tells
