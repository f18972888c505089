// A sweep's jobs as result rows, and their aggregates by group.
//
// A row holds the job's fields as text: job, role, state, alice_job (a Bob's or an
// observer's), game and every field of the job schema its role has (defaults filled in
// where the stored job leaves them out), and its metrics. A Bob's or an observer's row also
// shows the fields only Alices have (regularizer, beta, info_in_return, base_policy, ...)
// as his Alice's. Every Alice row carries her Bobs' summary: bob_best_<metric> from the
// Bob with the lowest final normalized_length, bob_mean_<metric> over all her finished
// Bobs; and her observer's observer_*, oracle_* and bayes_* metrics (the mean where she
// has several), with bob_over_bayes = bob_mean_normalized_length / bayes_normalized_length.
#pragma once

#include <algorithm>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

#include "common/job/fields.h"
#include "nlohmann/json.hpp"
#include "tells/v1/tells.pb.h"

namespace tells {

// A row's columns: the row's own (job, role, state, verified, alice_job, game), then the
// schema's value fields in schema order. Rows keep their fields by column, not by name.
const std::vector<std::string>& RowColumns();
// The column of a name; nullopt for a name that is no column.
std::optional<size_t> ColumnOf(std::string_view name);
inline constexpr size_t kJobColumn = 0, kRoleColumn = 1, kStateColumn = 2, kVerifiedColumn = 3,
                        kAliceJobColumn = 4, kGameColumn = 5;

// A row's fields as text, one per column ("" where the row has none), kept one after
// another in one string: a sweep's rows are many, their fields short.
class RowFields {
 public:
  RowFields();
  std::string_view operator[](size_t column) const {
    return std::string_view(text_).substr(Start(column), ends_[column] - Start(column));
  }
  void set(size_t column, std::string_view value);
  // std::out_of_range for a name that is no column.
  std::string_view at(std::string_view name) const;
  bool operator==(const RowFields&) const = default;

 private:
  uint32_t Start(size_t column) const { return column == 0 ? 0 : ends_[column - 1]; }
  std::string text_;
  std::vector<uint32_t> ends_;  // where each column's text ends in text_
};

// A row's metrics, in name order. Their names are held once for every row: a sweep's
// rows share the few the coordinator knows.
class Metrics {
 public:
  using Item = std::pair<std::string_view, double>;
  // Replaces the metrics with these (name, value) pairs, in any order.
  template <class Pairs>
  void Assign(const Pairs& pairs) {
    items_.clear();
    items_.reserve(pairs.size());
    for (const auto& [name, value] : pairs) items_.emplace_back(Interned(name), value);
    std::sort(items_.begin(), items_.end());
  }
  const double* find(std::string_view name) const;  // nullptr when absent
  bool contains(std::string_view name) const { return find(name) != nullptr; }
  double at(std::string_view name) const;  // std::out_of_range when absent
  void set(std::string_view name, double value);
  size_t size() const { return items_.size(); }
  bool empty() const { return items_.empty(); }
  std::vector<Item>::const_iterator begin() const { return items_.begin(); }
  std::vector<Item>::const_iterator end() const { return items_.end(); }
  bool operator==(const Metrics&) const = default;

 private:
  // The one copy of a metric's name, kept for the life of the process.
  static std::string_view Interned(std::string_view name);
  // Where `name` is, or would go.
  std::vector<Item>::const_iterator LowerBound(std::string_view name) const;
  std::vector<Item> items_;  // sorted by name
};

struct JobResult {
  RowFields fields;
  Metrics metrics;
  std::string_view field(std::string_view name) const;  // "" when the row has none
  bool done() const { return fields[kStateColumn] == "done"; }
};

// Rows are built job by job as the jobs arrive (`tells local` builds them while the sweep
// runs); Take adds the Bob summaries and his Alice's fields once every job is in (empty
// for a Bob whose Alice is not among the jobs added).
class RowBuilder {
 public:
  void Add(const v1::JobSummary& job);
  size_t size() const { return rows_.size(); }
  std::vector<JobResult> Take();

 private:
  // A field's default as a row shows it, worked out once per role and game.
  const std::string& Default(const FieldSpec& f, Role role, const std::string& game);

  std::vector<JobResult> rows_;
  std::map<std::tuple<Field, Role, std::string>, std::string> defaults_;
  std::map<int64_t, size_t> alices_;             // Alice job id -> her row
  std::map<int64_t, std::vector<size_t>> bobs_;  // Alice job id -> her Bobs' rows, in order
  std::map<int64_t, std::vector<size_t>> observers_;
};

std::vector<JobResult> BuildRows(const v1::ResultsReply& reply);

// Whether a metric is an observer's that its Alice's row carries (observer_*, oracle_*,
// bayes_*).
bool IsObserverMetric(std::string_view name);

// The schema's fields (seed aside) that differ between rows of one role, in schema order:
// what the sweeps varied. An empty field (a Bob whose Alice is not among the rows) is
// not a value.
std::vector<std::string> VaryingFields(const std::vector<JobResult>& rows);

// `by` with the varied fields it leaves out added after "regularizer" (or at the end):
// a default grouping never averages over jobs that the sweep configured differently.
std::vector<std::string> WithVaryingConfig(const std::vector<JobResult>& rows, std::vector<std::string> by);

// The names a row can be grouped by; GroupRows takes these.
std::vector<std::string> GroupableFields();

struct GroupRow {
  std::map<std::string, std::string> keys;
  int n = 0;
  std::map<std::string, std::pair<double, double>> stats;  // metric -> (mean, sample std)
};

// Groups rows by the named fields (finished jobs only) and aggregates every metric.
std::vector<GroupRow> GroupRows(const std::vector<JobResult>& rows, const std::vector<std::string>& by);

// A field's text as JSON of its type: numbers and booleans as such, the rest as strings,
// null where the row has none.
nlohmann::ordered_json TypedField(const std::string& name, std::string_view text);

}  // namespace tells
