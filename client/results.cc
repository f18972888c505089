#include "client/results.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <set>
#include <stdexcept>
#include <unordered_map>
#include <utility>

#include "absl/synchronization/mutex.h"
#include "client/names.h"
#include "common/base/strings.h"
#include "common/game/game.h"
#include "common/job/fields.h"

namespace tells {
namespace {

using json = nlohmann::json;

// Fields every row has besides the schema's, that it can be grouped by.
constexpr const char* kRowFields[] = {"job", "role", "state", "alice_job", "game"};

std::string JsonScalar(const json& v) { return v.is_string() ? v.get<std::string>() : v.dump(); }

bool IsValueField(const FieldSpec& f) {
  return f.type != FieldType::kText && f.type != FieldType::kPolicy && f.normal != Normal::kDerived;
}

// A field's default for a role as a row shows it; "" where it depends on a map's text.
std::string DefaultOf(const FieldSpec& f, Role role, const std::string& game) {
  if (f.default_from_game) return Game::IsBuiltin(game) ? Cat((*Game::Builtin(game))->max_steps()) : "";
  return JsonScalar(json(FieldJson(f, DefaultValue(f, role))));
}

// The column of each schema field that rows have (value fields), by Field.
size_t FieldColumn(const FieldSpec& f) {
  static const std::array<size_t, kNumFields> columns = [] {
    std::array<size_t, kNumFields> c{};
    for (const FieldSpec& g : JobFields()) {
      if (IsValueField(g)) c[static_cast<size_t>(g.field)] = *ColumnOf(g.name);
    }
    return c;
  }();
  return columns[static_cast<size_t>(f.field)];
}

// A follower's row shows the fields only Alices have as his Alice's ("" without her).
void ShowAliceFields(const JobResult* alice, Role role, JobResult* row) {
  for (const FieldSpec& f : JobFields()) {
    if (IsValueField(f) && f.alice && !HasField(f, role)) {
      const size_t c = FieldColumn(f);
      row->fields.set(c, alice == nullptr ? "" : alice->fields[c]);
    }
  }
}

}  // namespace

bool IsObserverMetric(std::string_view name) {
  return name.starts_with("observer_") || name.starts_with("oracle_") || name.starts_with("bayes_");
}

const std::vector<std::string>& RowColumns() {
  static const std::vector<std::string> columns = [] {
    // In the order of the k...Column constants.
    std::vector<std::string> c = {"job", "role", "state", "verified", "alice_job", "game"};
    for (const FieldSpec& f : JobFields()) {
      if (IsValueField(f) && f.field != Field::kRole) c.emplace_back(f.name);
    }
    return c;
  }();
  return columns;
}

std::optional<size_t> ColumnOf(std::string_view name) {
  static const auto* columns = [] {
    auto* m = new std::unordered_map<std::string_view, size_t>;
    for (size_t i = 0; i < RowColumns().size(); ++i) m->emplace(RowColumns()[i], i);
    return m;
  }();
  const auto it = columns->find(name);
  if (it == columns->end()) return std::nullopt;
  return it->second;
}

RowFields::RowFields() : ends_(RowColumns().size(), 0) {}

void RowFields::set(size_t column, std::string_view value) {
  const uint32_t start = Start(column);
  text_.replace(start, ends_[column] - start, value);
  const auto shift = static_cast<int64_t>(value.size()) - (ends_[column] - start);
  for (size_t c = column; c < ends_.size(); ++c) ends_[c] = static_cast<uint32_t>(ends_[c] + shift);
}

std::string_view RowFields::at(std::string_view name) const {
  const std::optional<size_t> c = ColumnOf(name);
  if (!c) throw std::out_of_range(Cat("no column '", name, "' in a result row"));
  return (*this)[*c];
}

std::string_view Metrics::Interned(std::string_view name) {
  static absl::Mutex mu;
  static auto* names = new std::set<std::string, std::less<>>;
  absl::MutexLock lock(&mu);
  auto it = names->find(name);
  if (it == names->end()) it = names->emplace(name).first;
  return *it;
}

std::vector<Metrics::Item>::const_iterator Metrics::LowerBound(std::string_view name) const {
  return std::lower_bound(items_.begin(), items_.end(), name,
                          [](const Item& item, std::string_view n) { return item.first < n; });
}

const double* Metrics::find(std::string_view name) const {
  const auto it = LowerBound(name);
  return it == items_.end() || it->first != name ? nullptr : &it->second;
}

double Metrics::at(std::string_view name) const {
  const double* v = find(name);
  if (v == nullptr) throw std::out_of_range(Cat("no metric '", name, "' in a result row"));
  return *v;
}

void Metrics::set(std::string_view name, double value) {
  const auto it = items_.begin() + (LowerBound(name) - items_.begin());  // a mutable one
  if (it != items_.end() && it->first == name) {
    it->second = value;
  } else {
    items_.emplace(it, Interned(name), value);
  }
}

std::string_view JobResult::field(std::string_view name) const {
  const std::optional<size_t> c = ColumnOf(name);
  return c ? fields[*c] : std::string_view();
}

void RowBuilder::Add(const v1::JobSummary& j) {
  JobResult r;
  const json config = json::parse(j.config_json(), nullptr, false);
  const bool object = config.is_object();
  const Role role = ParseRole(Name(j.role())).value_or(Role::kAlice);
  const bool follower = role != Role::kAlice;  // a Bob or an observer
  const std::string game = object ? JsonScalar(config.value("game", json(""))) : "";
  r.fields.set(kJobColumn, std::to_string(j.id()));
  r.fields.set(kRoleColumn, Name(j.role()));
  r.fields.set(kStateColumn, Name(j.state()));
  r.fields.set(kVerifiedColumn, j.verified() ? "true" : "false");
  r.fields.set(kAliceJobColumn, follower ? std::to_string(j.alice_job()) : "");
  r.fields.set(kGameColumn, game);
  for (const FieldSpec& f : JobFields()) {
    if (!IsValueField(f) || !HasField(f, role)) continue;
    const auto given = object ? config.find(f.name) : config.end();
    r.fields.set(FieldColumn(f), given != config.end() ? JsonScalar(*given) : Default(f, role, game));
  }
  r.metrics.Assign(j.metrics());
  if (follower) {
    (role == Role::kBob ? bobs_ : observers_)[j.alice_job()].push_back(rows_.size());
  } else {
    alices_[j.id()] = rows_.size();
  }
  rows_.push_back(std::move(r));
}

const std::string& RowBuilder::Default(const FieldSpec& f, Role role, const std::string& game) {
  auto key = std::make_tuple(f.field, role, game);
  auto it = defaults_.find(key);
  if (it == defaults_.end()) it = defaults_.emplace(std::move(key), DefaultOf(f, role, game)).first;
  return it->second;
}

std::vector<JobResult> RowBuilder::Take() {
  for (auto& [alice, list] : bobs_) {
    auto it = alices_.find(alice);
    // Her Bobs show her own fields (empty where she is not among the jobs); her row, their
    // best (lowest normalized_length) and mean.
    for (size_t b : list)
      ShowAliceFields(it == alices_.end() ? nullptr : &rows_[it->second], Role::kBob, &rows_[b]);
    if (it == alices_.end()) continue;
    JobResult& r = rows_[it->second];
    std::vector<const JobResult*> done;
    for (size_t b : list) {
      if (rows_[b].done() && rows_[b].metrics.contains("normalized_length")) done.push_back(&rows_[b]);
    }
    if (done.empty()) continue;
    const auto* best = *std::min_element(done.begin(), done.end(), [](const auto* a, const auto* b) {
      return a->metrics.at("normalized_length") < b->metrics.at("normalized_length");
    });
    r.metrics.set("bobs", static_cast<double>(done.size()));
    for (const char* m : {"normalized_length", "bob_beats_or_ties", "alice_beats_bob"}) {
      double sum = 0.0;
      for (const auto* b : done) sum += b->metrics.contains(m) ? b->metrics.at(m) : 0.0;
      r.metrics.set(Cat("bob_mean_", m), sum / static_cast<double>(done.size()));
      if (best->metrics.contains(m)) r.metrics.set(Cat("bob_best_", m), best->metrics.at(m));
    }
  }
  for (auto& [alice, list] : observers_) {
    auto it = alices_.find(alice);
    for (size_t o : list) {
      ShowAliceFields(it == alices_.end() ? nullptr : &rows_[it->second], Role::kObserver, &rows_[o]);
    }
    if (it == alices_.end()) continue;
    std::map<std::string_view, std::pair<double, int>> sums;
    for (size_t o : list) {
      if (!rows_[o].done()) continue;
      for (const auto& [m, v] : rows_[o].metrics) {
        if (!IsObserverMetric(m)) continue;
        sums[m].first += v;
        ++sums[m].second;
      }
    }
    JobResult& r = rows_[it->second];
    for (const auto& [m, sum] : sums) r.metrics.set(m, sum.first / sum.second);
    if (r.metrics.contains("bob_mean_normalized_length") && r.metrics.contains("bayes_normalized_length")) {
      r.metrics.set("bob_over_bayes",
                    r.metrics.at("bob_mean_normalized_length") / r.metrics.at("bayes_normalized_length"));
    }
  }
  alices_.clear();
  bobs_.clear();
  observers_.clear();
  return std::exchange(rows_, {});
}

std::vector<JobResult> BuildRows(const v1::ResultsReply& reply) {
  RowBuilder b;
  for (const auto& j : reply.jobs()) b.Add(j);
  return b.Take();
}

std::vector<std::string> VaryingFields(const std::vector<JobResult>& rows) {
  std::vector<size_t> roles;  // each row's, as an index
  roles.reserve(rows.size());
  for (const auto& r : rows)
    roles.push_back(static_cast<size_t>(ParseRole(r.fields[kRoleColumn]).value_or(Role::kAlice)));
  std::vector<std::string> out;
  for (const FieldSpec& f : JobFields()) {
    if (!IsValueField(f) || f.field == Field::kSeed || f.field == Field::kRole) continue;
    const size_t c = FieldColumn(f);
    std::array<std::string_view, 3> first{};  // per role, the first value seen
    bool varies = false;
    for (size_t i = 0; i < rows.size() && !varies; ++i) {
      const std::string_view v = rows[i].fields[c];
      if (v.empty()) continue;  // unknown
      std::string_view& seen = first.at(roles[i]);
      if (seen.empty()) seen = v;
      varies = seen != v;
    }
    if (varies) out.emplace_back(f.name);
  }
  return out;
}

std::vector<std::string> WithVaryingConfig(const std::vector<JobResult>& rows, std::vector<std::string> by) {
  auto at = std::find(by.begin(), by.end(), "regularizer");
  at = at == by.end() ? by.end() : at + 1;
  for (const std::string& f : VaryingFields(rows)) {
    if (std::find(by.begin(), by.end(), f) != by.end()) continue;
    at = by.insert(at, f) + 1;
  }
  return by;
}

std::vector<std::string> GroupableFields() {
  std::vector<std::string> out(std::begin(kRowFields), std::end(kRowFields));
  for (const FieldSpec& f : JobFields()) {
    if (IsValueField(f) && f.field != Field::kRole) out.emplace_back(f.name);
  }
  return out;
}

std::vector<GroupRow> GroupRows(const std::vector<JobResult>& rows, const std::vector<std::string>& by) {
  std::vector<std::optional<size_t>> columns(by.size());
  std::transform(by.begin(), by.end(), columns.begin(), [](const std::string& f) { return ColumnOf(f); });
  std::map<std::vector<std::string>, std::vector<const JobResult*>> groups;
  for (const auto& r : rows) {
    if (!r.done()) continue;
    std::vector<std::string> key;
    key.reserve(by.size());
    for (const auto& c : columns) key.emplace_back(c ? r.fields[*c] : "");
    groups[key].push_back(&r);
  }
  std::vector<GroupRow> out;
  for (const auto& [key, members] : groups) {
    GroupRow g;
    for (size_t i = 0; i < by.size(); ++i) g.keys[by[i]] = key[i];
    g.n = static_cast<int>(members.size());
    std::map<std::string_view, std::vector<double>> values;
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
      g.stats[std::string(m)] = {mean, sd};
    }
    out.push_back(std::move(g));
  }
  return out;
}

nlohmann::ordered_json TypedField(const std::string& name, std::string_view text) {
  if (text.empty()) return nullptr;
  const FieldSpec* f = FindField(name);
  const bool integer =
      name == "job" || name == "alice_job" || (f != nullptr && f->type == FieldType::kInteger);
  const bool number = f != nullptr && f->type == FieldType::kNumber;
  if ((f != nullptr && f->type == FieldType::kBool) || name == "verified") return text == "true";
  if (integer || number) {
    const json parsed = json::parse(text, nullptr, false);
    if (parsed.is_number()) return parsed;
  }
  return std::string(text);
}

}  // namespace tells
