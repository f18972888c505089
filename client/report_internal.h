// The parts of `tells report` (report.h): what it reads, and the class whose methods
// make the figures (report_figures.cc) and the summary with the paper's claims
// (report_summary.cc, report_claims.cc) and the observer's pages (report_observer.cc).
#pragma once

#include <cmath>
#include <initializer_list>
#include <map>
#include <ostream>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "client/connection.h"
#include "common/game/exact.h"
#include "common/game/game.h"
#include "nlohmann/json.hpp"
#include "tells/v1/tells.pb.h"

namespace tells::report {

using json = nlohmann::json;

// What an Alice's row is grouped by.
struct GroupKey {
  std::string game;
  std::string regularizer;
  bool info_in_return = true;
  double beta = 0.0;
  bool operator<(const GroupKey& o) const {
    return std::tie(game, regularizer, info_in_return, beta) <
           std::tie(o.game, o.regularizer, o.info_in_return, o.beta);
  }
  bool operator==(const GroupKey& o) const = default;
};

std::string BetaLabel(double b);
std::string Label(const GroupKey& k, bool with_iir);
std::string Color(double beta);

// A finished Alice, her finished Bobs and the best of them.
struct Alice {
  int64_t id = 0;
  GroupKey key;
  int64_t seed = 0;
  std::map<std::string, double> m;
  std::vector<const v1::JobSummary*> bobs;   // finished
  const v1::JobSummary* best = nullptr;      // lowest normalized_length
  const v1::JobSummary* observer = nullptr;  // her first finished observer, whose metrics m also holds
  json config;
};

struct Series {
  std::vector<double> x, y;
};

// Linear interpolation of a curve onto `grid` (clamped at the ends).
std::vector<double> Interpolate(const std::vector<double>& x, const std::vector<double>& y,
                                const std::vector<double>& grid);
// Mean of y over the points whose x falls in each bin (grid[i-1], grid[i]]; the previous
// bin's value where a bin is empty.
std::vector<double> BinnedMean(const std::vector<double>& x, const std::vector<double>& y,
                               const std::vector<double>& grid);
std::pair<double, double> MeanStd(const std::vector<double>& v);
std::string Num(double v, int digits = 3);

// One curve of a job's curves (as CurvesJson gives them) against its steps, its values
// times `scale`; empty where the job has no such curve.
Series Curve(const json& curves, const char* name, double scale = 1.0);

// The panel of figures 2 and 4 an Alice's lines go in: game/regularizer, "(local)" for
// info_in_return false where the Alices drawn differ in it.
std::string Panel(const GroupKey& k, bool mixed_info_in_return);
// The game a job's configuration names: its embedded map, else the built-in game.
absl::StatusOr<GamePtr> GameOf(const json& config);
// A policy as PolicyJson writes it, as the flat [g][s][a] table EvaluateExact takes.
std::vector<double> PolicyTable(const json& policy);

// Every finished Alice of `results` with her finished Bobs and first observer; the
// pointers are into `results`, which must outlive them.
std::vector<Alice> CollectAlices(const v1::ResultsReply& results);

// The series the figures draw (report_series.cc), shared by gnuplot and the dashboard.
// Figure 2: the mean of Bobs' curves on 201 steps up to the longest, or up to
// `max_step` (a grid several Alices' lines share; a curve is flat past its end).
Series MeanCurve(const std::vector<Series>& curves);
Series MeanCurve(const std::vector<Series>& curves, double max_step);
double LastStep(const std::vector<Series>& curves);
// Figure 3: the master- and own-key shares (%) of Alices' curves, binned onto 51 steps
// up to the longest and averaged.
struct KeyChoice {
  std::vector<double> step, master, own;
};
KeyChoice MeanKeyChoice(const std::vector<std::pair<Series, Series>>& curves);
// Figure 4: an observer's curve (observer_p_true, observer_bits) over Alice's first
// kMaxObservedSteps steps, each held at its last value after it ends: mean and std over
// the curves per step (empty without a curve).
inline constexpr size_t kMaxObservedSteps = 16;  // where the reading changes; flat after
struct Band {
  std::vector<double> mean, std;
};
Band ObservedBand(const std::vector<Series>& curves);
// Whether an Alice takes the master key in most episodes.
bool TookMasterKey(const Alice& a);
// Figure 3's bars: per Alice with Bobs, the master-key ones or the others, her Bobs' mean
// beats-or-ties rate (%).
std::vector<double> BeatsOrTiesPerAlice(const std::vector<const Alice*>& list, bool master);
// Figure 1's colour of each cell (not state: holding nothing) for one goal: KL[pi_g ||
// pi_0] in bits for the action regulariser, log2 p(s|g)/p(s) for the state one.
std::vector<double> PolicyHeat(const Game& g, const ExactEval& e, const std::string& regularizer, int goal);

// One of the paper's claims (or a statement beyond it) with its verdict, as the summary
// prints it: "- <statement>: **<verdict>**<detail>".
struct Claim {
  std::string statement;
  std::string verdict;  // reproduced, not reproduced, holds, does not hold, not tested, cannot judge
  std::string detail;   // why it could not be judged, or empty
  bool beyond_paper = false;
};

class Reporter {
 public:
  Reporter(Connection& c, std::string out) : c_(c), out_(std::move(out)) {}
  int Run(const std::vector<std::string>& sweeps);
  // Fetches the sweeps' results (what Run reads first), for the calls below.
  grpc::Status Load(const std::vector<std::string>& sweeps);
  const std::vector<Alice>& alices() const { return alices_; }
  bool mixed_info_in_return() const { return mixed_iir_; }
  // The claims the summary checks, in its order, and the observer's statements after them.
  std::vector<Claim> CheckClaims();

 private:
  // A summary row: the Alices of one group.
  struct Row {
    GroupKey key;
    int n = 0;
    std::map<std::string, std::pair<double, double>> stats;
    double master_share = NAN;  // share of Alices that took the master key (> 50% of episodes)
    double first_move_bits = NAN;
    int64_t alice_steps = 0;  // the fewest steps any of them was trained for
    int64_t bob_steps = 0;    // the fewest any of their Bobs was trained for (0: no Bobs)
  };

  void Collect();
  bool Fetch(bool curves, int64_t job, json* out);
  // Draws `body` (gnuplot commands, possibly a multiplot) once as PNG and once as SVG.
  int Gnuplot(const std::string& name, const std::string& body, int width, int height);
  std::string Data(const std::string& name) const;
  int Figure1();
  void Figure1Panels(const Alice& a, const Game& g, const std::vector<double>& pi,
                     std::vector<std::string>* panels);
  int Figure2();
  int Figure3();
  int Figure4();
  double FirstMoveBits(const Alice& a);
  void Summary();
  std::vector<Row> SummaryRows();
  Row SummaryRow(const GroupKey& key, const std::vector<const Alice*>& list);
  void WriteCsv(const std::vector<Row>& rows) const;
  void WriteMarkdown(const std::vector<Row>& rows);
  static const Row* Find(const std::vector<Row>& rows, const std::string& game, const std::string& reg,
                         double sign, bool iir);
  static double Mean(const Row* r, const char* m);
  void Claims(const std::vector<Row>& rows, std::ostream& md);
  static std::string TooSmall(std::initializer_list<const Row*> groups, bool bobs);
  // A claim's verdict, unless there is no data or the sweep is too small to test it.
  static std::string Verdict(std::initializer_list<const Row*> groups, bool bobs, bool known, bool ok);
  void NavClaims(const std::vector<Row>& rows, std::ostream& md);
  void KeydoorClaims(const std::vector<Row>& rows, std::ostream& md);
  void WriteObserverCsv(const std::vector<Row>& rows) const;
  void ObserverSection(const std::vector<Row>& rows, std::ostream& md);
  void ObserverClaims(const std::vector<Row>& rows, std::ostream& md);

  Connection& c_;
  std::string out_;
  v1::ResultsReply results_;
  std::vector<Alice> alices_;
  std::vector<std::string> names_;
  bool mixed_iir_ = false;
};

}  // namespace tells::report
