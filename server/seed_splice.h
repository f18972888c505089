// Jobs that differ only in their seed, made without parsing each: a job's stored document
// and its key text with the seed's digits cut out, so that each seed's job is the two
// halves with its digits between them, the same bytes the JSON writer and JobKey give
// (tests: Sweep.EverySeedsJobIsWhatParsingItAloneGives).
#pragma once

#include <optional>
#include <string>

#include "nlohmann/json.hpp"
#include "server/sweep.h"

namespace tells {

class SeedSplice {
 public:
  // nullopt if the job's text does not have exactly one seed member to cut around.
  static std::optional<SeedSplice> Of(nlohmann::ordered_json normalized);
  // The job of that seed: its stored document (keys sorted) and its key.
  PlannedAlice Job(int64_t seed) const;

 private:
  std::string doc_head_, doc_tail_, key_head_, key_tail_;
};

}  // namespace tells
