#include "client/results_print.h"

#include <algorithm>
#include <iostream>
#include <map>
#include <set>

#include "client/tables.h"
#include "common/base/strings.h"

namespace tells {
namespace {

using ojson = nlohmann::ordered_json;

// Metrics first in this order, then any others alphabetically.
const std::vector<std::string>& PreferredMetrics() {
  static const std::vector<std::string> m = {"i_action_bits",
                                             "i_state_bits",
                                             "exact_reward",
                                             "exact_length",
                                             "master_key_rate",
                                             "normalized_length",
                                             "bob_beats_or_ties",
                                             "alice_beats_bob",
                                             "bob_best_normalized_length",
                                             "bob_best_bob_beats_or_ties",
                                             "bob_mean_normalized_length",
                                             "bob_mean_bob_beats_or_ties",
                                             "observer_steps_to_90",
                                             "bayes_normalized_length",
                                             "oracle_normalized_length",
                                             "bob_over_bayes"};
  return m;
}

// Tables show the preferred metrics only (they are already wide); CSV and JSON show all.
template <class Rows, class Metrics>
std::vector<std::string> MetricColumns(const Rows& rows, Metrics metrics_of, bool all) {
  std::set<std::string, std::less<>> present;
  for (const auto& r : rows) {
    for (const auto& [m, v] : metrics_of(r)) present.emplace(m);
  }
  std::vector<std::string> cols;
  for (const auto& m : PreferredMetrics()) {
    if (present.contains(m)) cols.push_back(m);
  }
  if (!all) return cols;
  for (const auto& m : present) {
    if (std::find(cols.begin(), cols.end(), m) == cols.end()) cols.push_back(m);
  }
  return cols;
}

// The per-job columns: regularizer and beta always, the varied fields after them.
std::vector<std::string> FieldColumns(const std::vector<JobResult>& rows) {
  std::vector<std::string> fields = {"job", "role", "regularizer", "beta"};
  for (const std::string& f : VaryingFields(rows)) {
    if (std::find(fields.begin(), fields.end(), f) == fields.end()) fields.push_back(f);
  }
  for (const char* f : {"seed", "alice_job", "state"}) fields.emplace_back(f);
  // Shown once the coordinator verifies results by replication (a second run agreed).
  if (std::any_of(rows.begin(), rows.end(), [](const JobResult& r) { return r.field("verified") == "true"; }))
    fields.emplace_back("verified");
  return fields;
}

// JSON texts of the values rows repeat (a field's few values, the metrics' names), each
// made once by the JSON library, so that rows print as its dump(2) of them would.
class JsonTexts {
 public:
  const std::string& Name(std::string_view name) {
    return Cached(names_, name, [&] { return ojson(name).dump(); });
  }
  const std::string& Field(const std::string& field, std::string_view text) {
    return Cached(fields_[field], text, [&] { return TypedField(field, text).dump(); });
  }

 private:
  using Cache = std::map<std::string, std::string, std::less<>>;
  template <class Make>
  static const std::string& Cached(Cache& cache, std::string_view key, Make make) {
    auto it = cache.find(key);
    if (it == cache.end()) it = cache.emplace(key, make()).first;
    return it->second;
  }
  Cache names_;
  std::map<std::string, Cache> fields_;
};

// The rows as the JSON library's dump(2) of their array prints them, one row at a time
// rather than the whole array at once.
void PrintJsonRows(const std::vector<JobResult>& rows, const std::vector<std::string>& fields,
                   const std::vector<size_t>& columns, std::ostream& out) {
  JsonTexts texts;
  out << "[";
  for (size_t i = 0; i < rows.size(); ++i) {
    const JobResult& r = rows[i];
    const bool alice = r.fields[kRoleColumn] == "alice";
    out << (i ? ",\n  {" : "\n  {");
    const char* sep = "\n    ";
    for (size_t k = 0; k < fields.size(); ++k) {
      const size_t c = columns[k];
      if (c == kAliceJobColumn && alice) continue;
      const std::string_view text = r.fields[c];
      // A job id is its decimal digits, which is its JSON text too.
      const bool id = (c == kJobColumn || c == kAliceJobColumn) && !text.empty();
      out << sep << texts.Name(fields[k]) << ": "
          << (id ? text : std::string_view(texts.Field(fields[k], text)));
      sep = ",\n    ";
      if (c == kRoleColumn) out << sep << "\"game\": " << texts.Name(r.fields[kGameColumn]);
    }
    out << sep << "\"metrics\": {";
    const char* msep = "\n      ";
    for (const auto& [name, value] : r.metrics) {
      out << msep << texts.Name(name) << ": " << ojson(value).dump();
      msep = ",\n      ";
    }
    out << (r.metrics.empty() ? "}" : "\n    }") << "\n  }";
  }
  out << (rows.empty() ? "]" : "\n]") << "\n";
}

}  // namespace

void PrintRows(const std::vector<JobResult>& rows, const std::string& format, std::ostream& out) {
  const std::vector<std::string> fields = FieldColumns(rows);
  const auto metrics = MetricColumns(
      rows, [](const JobResult& r) -> const auto& { return r.metrics; }, format != "table");
  std::vector<size_t> columns(fields.size());  // the fields' columns in each row
  std::transform(fields.begin(), fields.end(), columns.begin(),
                 [](const std::string& f) { return *ColumnOf(f); });
  if (format == "json") {
    PrintJsonRows(rows, fields, columns, out);
    return;
  }
  std::vector<std::string> header = fields;
  header.insert(header.end(), metrics.begin(), metrics.end());
  const int digits = format == "csv" ? kCsvDigits : kTableDigits;
  auto cells_of = [&](const JobResult& r) {
    std::vector<std::string> cells;
    cells.reserve(header.size());
    for (const size_t c : columns) cells.emplace_back(r.fields[c]);
    for (const auto& m : metrics) {
      const double* v = r.metrics.find(m);
      cells.push_back(v == nullptr ? "" : FormatNumber(*v, digits));
    }
    return cells;
  };
  if (format == "csv") {  // row by row: a table needs every row for its widths, CSV does not
    PrintCsvLine(header, out);
    for (const auto& r : rows) PrintCsvLine(cells_of(r), out);
    return;
  }
  std::vector<std::vector<std::string>> table;
  table.reserve(rows.size());
  for (const auto& r : rows) table.push_back(cells_of(r));
  PrintTable(header, table, out);
}

void PrintGroups(const std::vector<GroupRow>& groups, const std::vector<std::string>& by,
                 const std::string& format, std::ostream& out) {
  const auto metrics = MetricColumns(
      groups, [](const GroupRow& g) -> const auto& { return g.stats; }, format != "table");
  if (format == "json") {
    ojson arr = ojson::array();
    for (const auto& g : groups) {
      ojson o;
      for (const auto& f : by) o[f] = TypedField(f, g.keys.at(f));
      o["n"] = g.n;
      for (const auto& m : metrics) {
        auto it = g.stats.find(m);
        if (it != g.stats.end()) o[m] = {{"mean", it->second.first}, {"std", it->second.second}};
      }
      arr.push_back(std::move(o));
    }
    out << arr.dump(2) << "\n";
    return;
  }
  std::vector<std::string> header = by;
  header.emplace_back("n");
  for (const auto& m : metrics) {
    if (format == "csv") {
      header.push_back(m + "_mean");
      header.push_back(m + "_std");
    } else {
      header.push_back(m);
    }
  }
  std::vector<std::vector<std::string>> table;
  for (const auto& g : groups) {
    std::vector<std::string> cells;
    cells.reserve(header.size());
    for (const auto& f : by) cells.push_back(g.keys.at(f));
    cells.push_back(std::to_string(g.n));
    for (const auto& m : metrics) {
      auto it = g.stats.find(m);
      if (format == "csv") {
        cells.push_back(it == g.stats.end() ? "" : FormatNumber(it->second.first, kCsvDigits));
        cells.push_back(it == g.stats.end() ? "" : FormatNumber(it->second.second, kCsvDigits));
      } else {
        cells.push_back(it == g.stats.end() ? ""
                                            : Cat(FormatNumber(it->second.first, kTableDigits), "±",
                                                  FormatNumber(it->second.second, kTableDigits)));
      }
    }
    table.push_back(std::move(cells));
  }
  PrintCsvOrTable(header, table, format, out);
}

void PrintResults(const std::vector<JobResult>& rows, const std::vector<std::string>& group_by,
                  const std::string& format, std::ostream& out) {
  if (group_by.empty()) {
    PrintRows(rows, format, out);
  } else {
    PrintGroups(GroupRows(rows, group_by), group_by, format, out);
  }
}

bool CheckGroupBy(const std::vector<std::string>& group_by) {
  const std::vector<std::string> known = GroupableFields();
  for (const auto& f : group_by) {
    if (std::find(known.begin(), known.end(), f) == known.end()) {
      std::cerr << "tells: results: --group-by: unknown field '" << f << "' (known: " << Join(known, ", ")
                << ")\n";
      return false;
    }
  }
  return true;
}

}  // namespace tells
