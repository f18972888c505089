// Reading a worker's result document (DESIGN.md "Job and result files") on the
// coordinator's hot path. A result is ~30 KB of JSON, most of it curves and the policy,
// which the coordinator stores as they are. Parsing it into a DOM and dumping the parts
// again cost more than everything else a completion does, so the canonical form written
// by tells-worker (compact, fixed key order, `"digest"` last) is checked by hashing the
// bytes as they are, validated by one grammar pass, and cut into its top-level members
// without converting a number. A document in any other (valid) form takes the slow path:
// parsed, re-serialised and hashed as before. Both paths give the same parts.
#pragma once

#include <map>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"

namespace tells {

struct ResultParts {
  std::string key;
  std::string digest;  // of the document without its digest member
  std::map<std::string, double> metrics;
  std::string curves_json;  // "{}" when the document has none
  std::string policy_json;  // empty for Bob results
  std::string policy_digest;
  bool canonical = false;  // read without a DOM: the document was in tells-worker's form
};

// Errors: InvalidArgument for a document that is not a result, DataLoss for a digest
// that does not match the content.
absl::StatusOr<ResultParts> ReadResultDocument(std::string_view doc);

// Whether `text` is one complete JSON value (RFC 8259), nested at most 64 deep.
bool IsJson(std::string_view text);

}  // namespace tells
