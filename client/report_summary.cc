// `tells report`'s summary (report.h): summary.csv and summary.md, mean ± std over the
// Alices of each group.
#include <filesystem>
#include <fstream>
#include <limits>

#include "client/report_internal.h"
#include "common/base/strings.h"
#include "common/game/exact.h"
#include "common/game/game.h"
#include "common/job/fields.h"

namespace tells::report {

namespace fs = std::filesystem;

// First-move information: mean KL[pi_g || pi_0] over spawn cells, in bits.
double Reporter::FirstMoveBits(const Alice& a) {
  json policy;
  if (!Fetch(false, a.id, &policy)) return NAN;
  auto game = GameOf(a.config);
  if (!game.ok()) return NAN;
  const ExactEval e = EvaluateExact(**game, PolicyTable(policy), (*game)->max_steps());
  double sum = 0.0;
  const auto spawns = (*game)->spawn_states(Role::kAlice);
  for (int goal = 0; goal < (*game)->num_goals(); ++goal) {
    for (int s : spawns) sum += e.kl_bits[goal * (*game)->num_states() + s];
  }
  return sum / static_cast<double>(spawns.size() * (*game)->num_goals());
}

namespace {

const std::vector<std::string>& SummaryMetrics() {
  static const std::vector<std::string> metrics = {"i_action_bits",
                                                   "i_state_bits",
                                                   "exact_reward",
                                                   "exact_length",
                                                   "exact_master_key_rate",
                                                   "bob_best_normalized_length",
                                                   "bob_mean_normalized_length",
                                                   "bob_mean_alice_beats_bob",
                                                   "bob_mean_bob_beats_or_ties"};
  return metrics;
}

// An Alice's observer readings and reference Bobs, and her trained Bobs beside them
// (bob_mean_nl: their mean normalized length, NaN without Bobs).
void AddObserverValues(const Alice& a, double bob_mean_nl,
                       std::map<std::string, std::vector<double>>* values) {
  if (a.observer == nullptr) return;
  for (const char* m :
       {"observer_steps_to_90", "observer_never_90", "observer_read_before_end", "bayes_normalized_length",
        "oracle_normalized_length", "bayes_alice_beats_bob", "oracle_alice_beats_bob"}) {
    if (a.m.contains(m)) (*values)[m].push_back(a.m.at(m));
  }
  if (a.best != nullptr)
    (*values)["bob_best_alice_beats_bob"].push_back(a.best->metrics().at("alice_beats_bob"));
  if (std::isnan(bob_mean_nl) || !a.m.contains("bayes_normalized_length")) return;
  (*values)["bob_over_bayes"].push_back(bob_mean_nl / a.m.at("bayes_normalized_length"));
}

}  // namespace

Reporter::Row Reporter::SummaryRow(const GroupKey& key, const std::vector<const Alice*>& list) {
  Row r;
  r.key = key;
  r.n = static_cast<int>(list.size());
  std::map<std::string, std::vector<double>> values;
  std::vector<double> first, master;
  r.alice_steps = std::numeric_limits<int64_t>::max();
  for (const Alice* a : list) {
    r.alice_steps = std::min(r.alice_steps, a->config.value("steps", int64_t{0}));
    for (const auto* b : a->bobs) {
      const auto config = json::parse(b->config_json(), nullptr, false);
      const int64_t steps =
          config.is_object() ? config.value("steps", static_cast<int64_t>(FieldOf(Field::kSteps).bob_default))
                             : 0;
      r.bob_steps = r.bob_steps == 0 ? steps : std::min(r.bob_steps, steps);
    }
    for (const auto& m :
         {"i_action_bits", "i_state_bits", "exact_reward", "exact_length", "exact_master_key_rate"}) {
      if (a->m.contains(m)) values[m].push_back(a->m.at(m));
    }
    if (a->m.contains("exact_master_key_rate"))
      master.push_back(a->m.at("exact_master_key_rate") > 0.5 ? 1.0 : 0.0);
    double bob_mean_nl = NAN;
    if (!a->bobs.empty()) {
      values["bob_best_normalized_length"].push_back(a->best->metrics().at("normalized_length"));
      double nl = 0, abb = 0, bot = 0;
      for (const auto* b : a->bobs) {
        nl += b->metrics().at("normalized_length");
        abb += b->metrics().at("alice_beats_bob");
        bot += b->metrics().at("bob_beats_or_ties");
      }
      const double n = static_cast<double>(a->bobs.size());
      bob_mean_nl = nl / n;
      values["bob_mean_normalized_length"].push_back(bob_mean_nl);
      values["bob_mean_alice_beats_bob"].push_back(abb / n);
      values["bob_mean_bob_beats_or_ties"].push_back(bot / n);
    }
    if (key.game != "keydoor") first.push_back(FirstMoveBits(*a));
    AddObserverValues(*a, bob_mean_nl, &values);
  }
  for (const auto& [m, v] : values) r.stats[m] = MeanStd(v);
  if (!master.empty()) r.master_share = MeanStd(master).first;
  if (!first.empty()) r.first_move_bits = MeanStd(first).first;
  return r;
}

void Reporter::WriteCsv(const std::vector<Row>& rows) const {
  std::ofstream csv(fs::path(out_) / "summary.csv");
  csv << "game,regularizer,info_in_return,beta,alices";
  for (const auto& m : SummaryMetrics()) csv << "," << m << "_mean," << m << "_std";
  csv << ",master_key_alice_share,first_move_bits\n";
  for (const auto& r : rows) {
    csv << r.key.game << "," << r.key.regularizer << "," << (r.key.info_in_return ? "true" : "false") << ","
        << r.key.beta << "," << r.n;
    for (const auto& m : SummaryMetrics()) {
      auto it = r.stats.find(m);
      csv << "," << (it == r.stats.end() ? "" : FormatNumber(it->second.first)) << ","
          << (it == r.stats.end() ? "" : FormatNumber(it->second.second));
    }
    csv << "," << (std::isnan(r.master_share) ? "" : FormatNumber(r.master_share)) << ","
        << (std::isnan(r.first_move_bits) ? "" : FormatNumber(r.first_move_bits)) << "\n";
  }
}

void Reporter::WriteMarkdown(const std::vector<Row>& rows) {
  std::ofstream md(fs::path(out_) / "summary.md");
  md << "# Summary of sweep " << Join(names_, ", ") << "\n\n";
  md << "Mean ± std over Alices. Bob metrics are per Alice first (best of her Bobs, or the mean over "
        "them).\n\n";
  md << "| game | regularizer | info in return | beta | Alices | I_action (bits) | I_state (bits) | reward | "
        "length | "
        "Bob norm. length (best) | Bob norm. length (mean) | Alice beats Bob | Bob beats or ties | "
        "master-key Alices |\n";
  md << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  auto cell = [&](const Row& r, const char* m) {
    auto it = r.stats.find(m);
    return it == r.stats.end() ? std::string("") : Cat(Num(it->second.first), " ± ", Num(it->second.second));
  };
  for (const auto& r : rows) {
    md << "| " << r.key.game << " | " << r.key.regularizer << " | " << (r.key.info_in_return ? "yes" : "no")
       << " | " << BetaLabel(r.key.beta) << " | " << r.n << " | " << cell(r, "i_action_bits") << " | "
       << cell(r, "i_state_bits") << " | " << cell(r, "exact_reward") << " | " << cell(r, "exact_length")
       << " | " << cell(r, "bob_best_normalized_length") << " | " << cell(r, "bob_mean_normalized_length")
       << " | " << cell(r, "bob_mean_alice_beats_bob") << " | " << cell(r, "bob_mean_bob_beats_or_ties")
       << " | " << (std::isnan(r.master_share) ? "" : Num(r.master_share, 2)) << " |\n";
  }
  md << "\n## The paper's claims\n\n";
  Claims(rows, md);
  ObserverSection(rows, md);
  md << "\nFigures: fig1_policies, fig2_best, fig2_mean, fig3_keydoor, fig4_observer (.png and .svg) where "
        "the sweep has the data.\n";
}

std::vector<Reporter::Row> Reporter::SummaryRows() {
  std::map<GroupKey, std::vector<const Alice*>> groups;
  for (const auto& a : alices_) groups[a.key].push_back(&a);
  std::vector<Row> rows;
  rows.reserve(groups.size());
  for (const auto& [key, list] : groups) rows.push_back(SummaryRow(key, list));
  return rows;
}

void Reporter::Summary() {
  const std::vector<Row> rows = SummaryRows();
  WriteCsv(rows);
  WriteMarkdown(rows);
}

}  // namespace tells::report
