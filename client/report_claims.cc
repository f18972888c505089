// The paper's claims, each checked against a report's summary rows (report.h).
#include <set>
#include <sstream>

#include "client/report_internal.h"
#include "common/base/strings.h"

namespace tells::report {

const Reporter::Row* Reporter::Find(const std::vector<Row>& rows, const std::string& game,
                                    const std::string& reg, double sign, bool iir) {
  const Row* best = nullptr;
  for (const auto& r : rows) {
    if (r.key.game != game || r.key.regularizer != reg || r.key.info_in_return != iir) continue;
    if ((sign > 0 && r.key.beta > 0) || (sign < 0 && r.key.beta < 0) || (sign == 0 && r.key.beta == 0)) {
      if (best == nullptr || std::fabs(r.key.beta) > std::fabs(best->key.beta)) best = &r;
    }
  }
  return best;
}
double Reporter::Mean(const Row* r, const char* m) {
  if (r == nullptr) return NAN;
  auto it = r->stats.find(m);
  return it == r->stats.end() ? NAN : it->second.first;
}

namespace {

// The paper's budgets: what a claim needs the Alices (and, if it is about Bobs, their
// Bobs) of every group it compares to have been trained for, 3 Alices a group at least.
constexpr int kMinAlices = 3;
constexpr int64_t kBobSteps = 200000;
int64_t AliceSteps(const std::string& game) { return game == "keydoor" ? 250000 : 100000; }

}  // namespace

// Whether a sweep is large enough to test a claim on these groups; if not, why not.
std::string Reporter::TooSmall(std::initializer_list<const Row*> groups, bool bobs) {
  for (const Row* r : groups) {
    if (r == nullptr) continue;
    if (r->n < kMinAlices || r->alice_steps < AliceSteps(r->key.game) || (bobs && r->bob_steps < kBobSteps)) {
      return Cat("**cannot judge**: too small a sweep (", r->n, " Alices a group, trained ", r->alice_steps,
                 " steps", bobs ? Cat(", their Bobs ", r->bob_steps) : std::string(), "; the claim needs ",
                 kMinAlices, " Alices a group at the paper's ", AliceSteps(r->key.game), " steps",
                 bobs ? Cat(", Bobs at ", kBobSteps) : std::string(), ")");
    }
  }
  return "";
}

std::string Reporter::Verdict(std::initializer_list<const Row*> groups, bool bobs, bool known, bool ok) {
  if (!known) return "**not tested** (no data)";
  std::string small = TooSmall(groups, bobs);
  if (!small.empty()) return small;
  return ok ? "**reproduced**" : "**not reproduced**";
}

namespace {

// A summary line "- <statement>: **<verdict>**<detail>" as a claim.
Claim ParseClaim(const std::string& line) {
  Claim c;
  const size_t open = line.rfind(": **");
  if (line.rfind("- ", 0) != 0 || open == std::string::npos) return c;
  c.statement = line.substr(2, open - 2);
  const size_t start = open + 4, close = line.find("**", start);
  c.verdict = line.substr(start, close == std::string::npos ? std::string::npos : close - start);
  std::string rest = close == std::string::npos ? "" : line.substr(close + 2);
  if (rest.rfind(": ", 0) == 0) rest = rest.substr(2);
  if (rest.size() >= 3 && rest.rfind(" (", 0) == 0 && rest.back() == ')')
    rest = rest.substr(2, rest.size() - 3);
  c.detail = rest;
  const std::string beyond = "beyond the paper: ";
  c.beyond_paper = c.statement.rfind(beyond, 0) == 0;
  if (c.beyond_paper) c.statement = c.statement.substr(beyond.size());
  return c;
}

}  // namespace

std::vector<Claim> Reporter::CheckClaims() {
  const std::vector<Row> rows = SummaryRows();
  std::ostringstream md;
  Claims(rows, md);
  ObserverClaims(rows, md);
  std::vector<Claim> claims;
  std::istringstream lines(md.str());
  for (std::string line; std::getline(lines, line);) {
    Claim c = ParseClaim(line);
    if (!c.statement.empty()) claims.push_back(std::move(c));
  }
  return claims;
}

void Reporter::Claims(const std::vector<Row>& rows, std::ostream& md) {
  NavClaims(rows, md);
  std::set<std::string> games;
  for (const auto& r : rows) games.insert(r.key.game);
  if (games.contains("keydoor")) KeydoorClaims(rows, md);
}

void Reporter::NavClaims(const std::vector<Row>& rows, std::ostream& md) {
  for (const std::string reg : {"action", "state"}) {
    const Row* s = Find(rows, "nav5x5", reg, +1, true);
    const Row* z = Find(rows, "nav5x5", reg, 0, true);
    const Row* h = Find(rows, "nav5x5", reg, -1, true);
    if (s == nullptr && h == nullptr) continue;
    const char* info = reg == "action" ? "i_action_bits" : "i_state_bits";
    const double is = Mean(s, info), iz = Mean(z, info), ih = Mean(h, info);
    md << "- nav5x5, " << reg
       << " information orders with beta (sharing > unregularised > hiding): " << Num(is) << " > " << Num(iz)
       << " > " << Num(ih) << " bits: "
       << Verdict({s, z, h}, false, !std::isnan(is) && !std::isnan(ih),
                  is > ih && (std::isnan(iz) || (is > iz && iz > ih)))
       << "\n";
    if (reg == "action" && s && h) {
      md << "- nav5x5, the sharing Alice signals the goal with her first move, the hiding one does not: "
            "first-move "
         << "KL[π_g||π_0] " << Num(s->first_move_bits) << " vs " << Num(h->first_move_bits) << " bits: "
         << Verdict({s, h}, false, !std::isnan(s->first_move_bits) && !std::isnan(h->first_move_bits),
                    s->first_move_bits > h->first_move_bits + 0.1)
         << "\n";
    }
    for (const char* which : {"bob_best_normalized_length", "bob_mean_normalized_length"}) {
      const double ns = Mean(s, which), nz = Mean(z, which), nh = Mean(h, which);
      const bool known = !std::isnan(ns) && !std::isnan(nh);
      md << "- nav5x5, " << reg << ": hiding makes Bob slower than sharing (paper: about 30%), "
         << (std::string(which).find("best") != std::string::npos ? "best-of-N Bob" : "mean over Bobs")
         << ": normalized length " << Num(ns) << " (β>0), " << Num(nz) << " (β=0), " << Num(nh)
         << " (β<0), hiding/sharing = " << (known ? Num(nh / ns, 2) : "n/a") << ": "
         << Verdict({s, z, h}, true, known, known && nh / ns >= 1.1) << "\n";
    }
    const double as = Mean(s, "bob_mean_alice_beats_bob"), az = Mean(z, "bob_mean_alice_beats_bob"),
                 ah = Mean(h, "bob_mean_alice_beats_bob");
    const bool known = !std::isnan(as) && !std::isnan(ah);
    md << "- nav5x5, " << reg
       << ": hiding raises how often Alice beats Bob, unregularised in between: " << Num(as) << " (β>0), "
       << Num(az) << " (β=0), " << Num(ah) << " (β<0): "
       << Verdict({s, z, h}, true, known,
                  known && ah > as + 0.03 && (std::isnan(az) || (az >= as - 0.02 && az <= ah + 0.02)))
       << "\n";
  }
}

void Reporter::KeydoorClaims(const std::vector<Row>& rows, std::ostream& md) {
  for (const bool iir : {true, false}) {
    const Row* s = Find(rows, "keydoor", "action", +1, iir);
    const Row* z = Find(rows, "keydoor", "action", 0, iir);
    const Row* h = Find(rows, "keydoor", "action", -1, iir);
    if (h == nullptr) continue;
    const char* setting =
        iir ? "info in the return (Algorithm 1)" : "local KL gradient only (the May 2018 code)";
    const double mh = h->master_share;
    const double ms = s ? s->master_share : NAN, mz = z ? z->master_share : NAN;
    md << "- keydoor, " << setting
       << ": about half of the hiding Alices take the master key, none of the others: "
       << "share of Alices " << Num(mh, 2) << " (β<0, n=" << h->n << "), " << Num(mz, 2) << " (β=0), "
       << Num(ms, 2) << " (β>0): "
       << Verdict({s, z, h}, false, !std::isnan(mh),
                  mh >= 0.25 && mh <= 0.75 && (std::isnan(mz) || mz <= 0.1) && (std::isnan(ms) || ms <= 0.1))
       << "\n";
    const double bs = Mean(s, "bob_mean_bob_beats_or_ties"), bz = Mean(z, "bob_mean_bob_beats_or_ties");
    md << "- keydoor, " << setting
       << ": Bob beats or ties ~100% against unregularised and sharing Alices: " << Num(bz) << " (β=0), "
       << Num(bs) << " (β>0): "
       << Verdict({s, z}, true, !std::isnan(bz) || !std::isnan(bs),
                  (std::isnan(bz) || bz >= 0.9) && (std::isnan(bs) || bs >= 0.9))
       << "\n";
    // Against master-key Alices only.
    std::vector<double> vs;
    for (const auto& a : alices_) {
      if (a.key.game != "keydoor" || a.key.info_in_return != iir || a.key.beta >= 0 || a.bobs.empty())
        continue;
      if (!a.m.contains("exact_master_key_rate") || a.m.at("exact_master_key_rate") <= 0.5) continue;
      double sum = 0;
      for (const auto* b : a.bobs) sum += b->metrics().at("bob_beats_or_ties");
      vs.push_back(sum / static_cast<double>(a.bobs.size()));
    }
    const double bm = MeanStd(vs).first;
    md << "- keydoor, " << setting
       << ": against master-key Alices Bob beats or ties much less than half the time: " << Num(bm)
       << " (n=" << vs.size() << "): " << Verdict({h}, true, !vs.empty(), bm < 0.5) << "\n";
  }
}

}  // namespace tells::report
