// Sweep files (docs/cli.md, "Sweep files"): YAML -> the grid of Alice jobs and, for each
// Alice, her dependent Bob jobs.
//
//   name: paper-nav
//   game: nav5x5                # nav5x5 | keydoor | path to a map file
//   priority: 0                 # optional; higher runs first, equal ones share fairly
//   alice:
//     regularizer: [action, state]   # a list is a grid axis, a scalar a fixed value
//     beta: [0.025, 0.0, -0.025]
//     seeds: 5                   # 1..5, or an explicit list [11, 12, 13]
//     steps: 100000              # any Alice field of docs/job-fields.md
//   bob:                         # optional: no Bobs without it
//     per_alice: 10              # Bob seeds 1..10 for every Alice
//     steps: 200000              # any Bob hyper-parameter, scalar or list
//   observer:                    # optional: no observers without it; `observer: true`
//     eval_episodes: 10000       # or a mapping gives every Alice one (seed 1)
//
// Every problem is reported as `file:line:col: field: reason` before anything is stored.
#pragma once

#include <cstddef>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace tells {

struct PlannedAlice {
  std::string config_json;  // normalised job document
  std::string key;
};
// A job that follows an Alice: a Bob or an observer.
struct PlannedBob {
  size_t alice;             // index into SweepPlan::alices
  std::string config_json;  // job document without the Alice policy (added when she is done)
};
struct SweepPlan {
  std::string name;
  int32_t priority = 0;
  std::vector<PlannedAlice> alices;
  std::vector<PlannedBob> bobs;
  std::vector<PlannedBob> observers;
  size_t size() const { return alices.size() + bobs.size() + observers.size(); }
};

struct SweepLimits {
  size_t max_jobs = 100000;
  size_t max_yaml_bytes = 1 << 20;
  // Expansion stops here (DEADLINE_EXCEEDED): a submit does not outlive its call.
  absl::Time deadline = absl::InfiniteFuture();
};

// The YAML documents of a sweep file (separated by `---` lines), each padded with the
// lines before it so that errors give the file's own line numbers. Blank ones are left out.
std::vector<std::string> SweepDocuments(std::string_view text);

// `files` holds the text of map files the sweep refers to (`game: path`), keyed by the
// path as written in the sweep; the client reads them and sends them along.
absl::StatusOr<SweepPlan> ExpandSweep(std::string_view yaml, std::string_view source,
                                      const std::map<std::string, std::string>& files,
                                      const SweepLimits& limits);

}  // namespace tells
