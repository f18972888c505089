// Turning a sweep's jobs into result rows, aggregates and printed tables.
//
// Every Alice row also carries her Bobs' summary (SPEC.md, "Best-of-N Bob per Alice"):
// bob_best_<metric> from the Bob with the lowest final normalized_length, and
// bob_mean_<metric> over all her finished Bobs.
#pragma once

#include <map>
#include <ostream>
#include <string>
#include <vector>

#include "common/base/strings.h"
#include "tells/v1/tells.pb.h"

namespace tells {

struct ResultRow2 {
  std::map<std::string, std::string> fields;  // job, role, regularizer, beta, seed, alice_job, state, ...
  std::map<std::string, double> metrics;
};

// Rows are built job by job as the jobs arrive (`tells local` builds them while the sweep
// runs); Take adds the Bob summaries to the Alice rows once every job is in. A Bob's
// regularizer, beta and info_in_return are her Alice's, empty if the Alice is not among
// the jobs added.
class RowBuilder {
 public:
  void Add(const v1::JobSummary& job);
  size_t size() const { return rows_.size(); }
  std::vector<ResultRow2> Take();

 private:
  std::vector<ResultRow2> rows_;
  std::map<int64_t, size_t> alices_;             // Alice job id -> her row
  std::map<int64_t, std::vector<size_t>> bobs_;  // Alice job id -> her Bobs' rows, in order
};

std::vector<ResultRow2> BuildRows(const v1::ResultsReply& reply);

struct GroupRow {
  std::map<std::string, std::string> keys;
  int n = 0;
  std::map<std::string, std::pair<double, double>> stats;  // metric -> (mean, sample std)
};

// `by` with the Alice config fields that it leaves out and the rows' Alices differ in
// (info_in_return, base_policy) added after "regularizer" (or at the end): a default
// grouping never averages over jobs that the sweep configured differently.
std::vector<std::string> WithVaryingConfig(const std::vector<ResultRow2>& rows, std::vector<std::string> by);

// Groups rows by the named fields (finished jobs only) and aggregates every metric.
std::vector<GroupRow> GroupRows(const std::vector<ResultRow2>& rows, const std::vector<std::string>& by);

void PrintRows(const std::vector<ResultRow2>& rows, const std::string& format, std::ostream& out);
void PrintGroups(const std::vector<GroupRow>& groups, const std::vector<std::string>& by,
                 const std::string& format, std::ostream& out);

// Fixed-width table printing shared by the commands.
void PrintTable(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows,
                std::ostream& out);
// CSV when format is "csv", else the fixed-width table.
void PrintCsvOrTable(const std::vector<std::string>& header,
                     const std::vector<std::vector<std::string>>& rows, const std::string& format,
                     std::ostream& out);
// Numbers are printed with FormatNumber (common/base/strings.h): CSV keeps 6 significant
// digits (what a C++ stream writes by default), the table 4.
inline constexpr int kCsvDigits = 6;
inline constexpr int kTableDigits = 4;

}  // namespace tells
