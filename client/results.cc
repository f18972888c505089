#include "client/results.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <set>
#include <utility>

#include "common/base/strings.h"
#include "nlohmann/json.hpp"

namespace tells {
namespace {

using json = nlohmann::json;
using ojson = nlohmann::ordered_json;

const char* StateName(v1::JobState s) {
  switch (s) {
    case v1::JOB_STATE_BLOCKED:
      return "blocked";
    case v1::JOB_STATE_PENDING:
      return "pending";
    case v1::JOB_STATE_LEASED:
      return "running";
    case v1::JOB_STATE_DONE:
      return "done";
    case v1::JOB_STATE_FAILED:
      return "failed";
    case v1::JOB_STATE_CANCELLED:
      return "cancelled";
    default:
      return "?";
  }
}

std::string JsonScalar(const json& v) { return v.is_string() ? v.get<std::string>() : v.dump(); }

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
                                             "bob_mean_bob_beats_or_ties"};
  return m;
}

// Tables show the preferred metrics only (they are already wide); csv and json show all.
std::vector<std::string> MetricColumns(const std::set<std::string>& present, bool all) {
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

std::string CsvEscape(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

}  // namespace

void PrintCsvOrTable(const std::vector<std::string>& header,
                     const std::vector<std::vector<std::string>>& rows, const std::string& format,
                     std::ostream& out) {
  if (format != "csv") {
    PrintTable(header, rows, out);
    return;
  }
  for (size_t i = 0; i < header.size(); ++i) out << (i ? "," : "") << CsvEscape(header[i]);
  out << "\n";
  for (const auto& r : rows) {
    for (size_t i = 0; i < r.size(); ++i) out << (i ? "," : "") << CsvEscape(r[i]);
    out << "\n";
  }
}

namespace {

// The fields a Bob's row takes from her Alice's config.
constexpr const char* kAliceFields[] = {"regularizer", "beta", "info_in_return", "base_policy"};

// Whether any row's Alice trained against the posterior base policy: only then do the
// printed rows show the base policy (the paper's, "prior", is every job's before it).
bool AnyPosterior(const std::vector<ResultRow2>& rows) {
  return std::any_of(rows.begin(), rows.end(),
                     [](const ResultRow2& r) { return r.fields.at("base_policy") == "posterior"; });
}

}  // namespace

void RowBuilder::Add(const v1::JobSummary& j) {
  ResultRow2 r;
  const json config = json::parse(j.config_json(), nullptr, false);
  const bool object = config.is_object();
  r.fields["job"] = std::to_string(j.id());
  r.fields["role"] = j.role();
  r.fields["game"] = object ? JsonScalar(config.value("game", json(""))) : "";
  const bool bob = j.role() == "bob";
  for (const char* f : kAliceFields) {
    r.fields[f] = !bob && object && config.contains(f) ? JsonScalar(config[f]) : "";
  }
  // What a job without them means (a stored config has info_in_return; one from before
  // the option has no base_policy).
  if (!bob && r.fields["info_in_return"].empty()) r.fields["info_in_return"] = "true";
  if (!bob && r.fields["base_policy"].empty()) r.fields["base_policy"] = "prior";
  r.fields["seed"] = object && config.contains("seed") ? JsonScalar(config["seed"]) : "";
  r.fields["alice_job"] = bob ? std::to_string(j.alice_job()) : "";
  r.fields["state"] = StateName(j.state());
  r.metrics.insert(j.metrics().begin(), j.metrics().end());
  if (bob) {
    bobs_[j.alice_job()].push_back(rows_.size());
  } else if (j.role() == "alice") {
    alices_[j.id()] = rows_.size();
  }
  rows_.push_back(std::move(r));
}

std::vector<ResultRow2> RowBuilder::Take() {
  for (const auto& [alice, list] : bobs_) {
    auto it = alices_.find(alice);
    if (it == alices_.end()) continue;
    // Her Bobs show her config; her row, their best (lowest normalized_length) and mean.
    ResultRow2& r = rows_[it->second];
    std::vector<const ResultRow2*> done;
    for (size_t b : list) {
      ResultRow2& bob = rows_[b];
      for (const char* f : kAliceFields) bob.fields[f] = r.fields.at(f);
      if (bob.fields.at("state") == "done" && bob.metrics.contains("normalized_length")) done.push_back(&bob);
    }
    if (done.empty()) continue;
    const auto* best = *std::min_element(done.begin(), done.end(), [](const auto* a, const auto* b) {
      return a->metrics.at("normalized_length") < b->metrics.at("normalized_length");
    });
    r.metrics["bobs"] = static_cast<double>(done.size());
    for (const char* m : {"normalized_length", "bob_beats_or_ties", "alice_beats_bob"}) {
      double sum = 0.0;
      for (const auto* b : done) sum += b->metrics.contains(m) ? b->metrics.at(m) : 0.0;
      r.metrics[Cat("bob_mean_", m)] = sum / static_cast<double>(done.size());
      if (best->metrics.contains(m)) r.metrics[Cat("bob_best_", m)] = best->metrics.at(m);
    }
  }
  alices_.clear();
  bobs_.clear();
  return std::exchange(rows_, {});
}

std::vector<ResultRow2> BuildRows(const v1::ResultsReply& reply) {
  RowBuilder b;
  for (const auto& j : reply.jobs()) b.Add(j);
  return b.Take();
}

std::vector<std::string> WithVaryingConfig(const std::vector<ResultRow2>& rows, std::vector<std::string> by) {
  auto at = std::find(by.begin(), by.end(), "regularizer");
  at = at == by.end() ? by.end() : at + 1;
  for (const char* f : {"info_in_return", "base_policy"}) {
    if (std::find(by.begin(), by.end(), f) != by.end()) continue;
    std::set<std::string> seen;
    for (const auto& r : rows) {
      if (r.fields.at("role") == "alice") seen.insert(r.fields.at(f));
    }
    if (seen.size() > 1) at = by.insert(at, f) + 1;
  }
  return by;
}

std::vector<GroupRow> GroupRows(const std::vector<ResultRow2>& rows, const std::vector<std::string>& by) {
  std::map<std::vector<std::string>, std::vector<const ResultRow2*>> groups;
  for (const auto& r : rows) {
    if (r.fields.at("state") != "done") continue;
    std::vector<std::string> key;
    for (const auto& f : by) {
      auto it = r.fields.find(f);
      key.push_back(it == r.fields.end() ? "" : it->second);
    }
    groups[key].push_back(&r);
  }
  std::vector<GroupRow> out;
  for (const auto& [key, members] : groups) {
    GroupRow g;
    for (size_t i = 0; i < by.size(); ++i) g.keys[by[i]] = key[i];
    g.n = static_cast<int>(members.size());
    std::map<std::string, std::vector<double>> values;
    for (const auto* r : members) {
      for (const auto& [m, v] : r->metrics) values[m].push_back(v);
    }
    for (const auto& [m, vs] : values) {
      double mean = 0.0;
      for (double v : vs) mean += v;
      mean /= static_cast<double>(vs.size());
      double var = 0.0;
      for (double v : vs) var += (v - mean) * (v - mean);
      const double sd = vs.size() > 1 ? std::sqrt(var / static_cast<double>(vs.size() - 1)) : 0.0;
      g.stats[m] = {mean, sd};
    }
    out.push_back(std::move(g));
  }
  return out;
}

// Display width of UTF-8 text (code points; the table has no wide characters).
static size_t Width(const std::string& s) {
  size_t n = 0;
  for (unsigned char c : s) n += (c & 0xc0) != 0x80;
  return n;
}

void PrintTable(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows,
                std::ostream& out) {
  std::vector<size_t> width(header.size());
  for (size_t c = 0; c < header.size(); ++c) width[c] = Width(header[c]);
  for (const auto& r : rows) {
    for (size_t c = 0; c < r.size() && c < width.size(); ++c) width[c] = std::max(width[c], Width(r[c]));
  }
  auto line = [&](const std::vector<std::string>& cells) {
    for (size_t c = 0; c < header.size(); ++c) {
      const std::string& s = c < cells.size() ? cells[c] : "";
      out << s << std::string(width[c] - Width(s) + (c + 1 < header.size() ? 2 : 0), ' ');
    }
    out << "\n";
  };
  line(header);
  for (const auto& r : rows) line(r);
}

void PrintRows(const std::vector<ResultRow2>& rows, const std::string& format, std::ostream& out) {
  std::vector<std::string> fields = {"job", "role", "regularizer", "beta", "seed", "alice_job", "state"};
  const bool base_policy = AnyPosterior(rows);
  if (base_policy) fields.insert(fields.begin() + 4, "base_policy");
  std::set<std::string> present;
  for (const auto& r : rows) {
    for (const auto& [m, v] : r.metrics) present.insert(m);
  }
  const auto metrics = MetricColumns(present, format != "table");
  if (format == "json") {
    ojson arr = ojson::array();
    for (const auto& r : rows) {
      ojson o;
      o["job"] = std::stoll(r.fields.at("job"));
      o["role"] = r.fields.at("role");
      o["game"] = r.fields.at("game");
      o["regularizer"] = r.fields.at("regularizer");
      const json beta = json::parse(r.fields.at("beta"), nullptr, false);
      o["beta"] = beta.is_discarded() ? json(nullptr) : beta;
      if (base_policy) o["base_policy"] = r.fields.at("base_policy");
      const json seed = json::parse(r.fields.at("seed"), nullptr, false);
      o["seed"] = seed.is_discarded() ? json(nullptr) : seed;
      if (r.fields.at("role") == "bob") o["alice_job"] = std::stoll(r.fields.at("alice_job"));
      o["state"] = r.fields.at("state");
      ojson m = ojson::object();
      for (const auto& [k, v] : r.metrics) m[k] = v;
      o["metrics"] = m;
      arr.push_back(std::move(o));
    }
    out << arr.dump(2) << "\n";
    return;
  }
  std::vector<std::string> header = fields;
  header.insert(header.end(), metrics.begin(), metrics.end());
  std::vector<std::vector<std::string>> table;
  for (const auto& r : rows) {
    std::vector<std::string> cells;
    cells.reserve(fields.size() + metrics.size());
    for (const auto& f : fields) cells.push_back(r.fields.at(f));
    for (const auto& m : metrics) {
      auto it = r.metrics.find(m);
      cells.push_back(
          it == r.metrics.end() ? "" : FormatNumber(it->second, format == "csv" ? kCsvDigits : kTableDigits));
    }
    table.push_back(std::move(cells));
  }
  PrintCsvOrTable(header, table, format, out);
}

void PrintGroups(const std::vector<GroupRow>& groups, const std::vector<std::string>& by,
                 const std::string& format, std::ostream& out) {
  std::set<std::string> present;
  for (const auto& g : groups) {
    for (const auto& [m, s] : g.stats) present.insert(m);
  }
  const auto metrics = MetricColumns(present, format != "table");
  if (format == "json") {
    ojson arr = ojson::array();
    for (const auto& g : groups) {
      ojson o;
      for (const auto& f : by) o[f] = g.keys.at(f);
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
    cells.reserve(by.size() + 1 + 2 * metrics.size());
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

}  // namespace tells
