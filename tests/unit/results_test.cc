// Result rows (client/results.h): built job by job in any order they arrive, with the
// Bob summaries of docs/model.md, and numbers printed as printf's %g would.
#include "client/results.h"

#include "client/results_print.h"
#include "client/tables.h"
#include "common/base/strings.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "nlohmann/json.hpp"

namespace tells {
namespace {

v1::JobSummary Job(int64_t id, const std::string& role, int64_t alice, const nlohmann::json& config,
                   const std::map<std::string, double>& metrics, v1::JobState state = v1::JOB_STATE_DONE) {
  v1::JobSummary j;
  j.set_id(id);
  j.set_role(role == "bob" ? v1::ROLE_BOB : v1::ROLE_ALICE);
  j.set_alice_job(alice);
  j.set_config_json(config.dump());
  j.set_state(state);
  for (const auto& [k, v] : metrics) (*j.mutable_metrics())[k] = v;
  return j;
}

// Two Alices, three Bobs of the first (one failed), one of the second, one of an Alice
// not in the reply.
v1::ResultsReply Sweep() {
  v1::ResultsReply r;
  const nlohmann::json a1 = {
      {"role", "alice"}, {"game", "nav5x5"}, {"regularizer", "action"}, {"beta", 0.025}, {"seed", 1}};
  const nlohmann::json a2 = {{"role", "alice"}, {"game", "nav5x5"}, {"regularizer", "state"},
                             {"beta", -0.5},    {"seed", 2},        {"info_in_return", true}};
  const nlohmann::json bob = {{"role", "bob"}, {"game", "nav5x5"}, {"seed", 7}};
  *r.add_jobs() = Job(1, "alice", 0, a1, {{"exact_reward", 0.9}});
  *r.add_jobs() = Job(2, "alice", 0, a2, {{"exact_reward", 0.8}});
  *r.add_jobs() = Job(3, "bob", 1, bob, {{"normalized_length", 1.5}, {"bob_beats_or_ties", 0.25}});
  *r.add_jobs() = Job(4, "bob", 1, bob, {{"normalized_length", 1.25}, {"bob_beats_or_ties", 0.75}});
  *r.add_jobs() = Job(5, "bob", 1, bob, {{"normalized_length", 0.5}}, v1::JOB_STATE_FAILED);
  *r.add_jobs() = Job(6, "bob", 2, bob, {{"normalized_length", 2.0}, {"alice_beats_bob", 1.0}});
  *r.add_jobs() = Job(7, "bob", 99, bob, {{"normalized_length", 3.0}});
  return r;
}

TEST(ResultRows, BobsShowTheirAliceAndAliceRowsSummariseTheirFinishedBobs) {
  const auto rows = BuildRows(Sweep());
  ASSERT_EQ(rows.size(), 7u);
  EXPECT_EQ(rows[0].fields.at("regularizer"), "action");
  EXPECT_EQ(rows[0].fields.at("beta"), "0.025");
  EXPECT_EQ(rows[0].fields.at("seed"), "1");
  EXPECT_EQ(rows[0].fields.at("alice_job"), "");
  EXPECT_EQ(rows[2].fields.at("regularizer"), "action");  // her Alice's
  EXPECT_EQ(rows[2].fields.at("seed"), "7");              // its own
  EXPECT_EQ(rows[2].fields.at("alice_job"), "1");
  EXPECT_EQ(rows[5].fields.at("info_in_return"), "true");
  EXPECT_EQ(rows[6].fields.at("regularizer"), "");  // her Alice is not there
  EXPECT_EQ(rows[4].fields.at("state"), "failed");
  // Alice 1: Bobs 3 and 4 finished (5 failed and does not count); best is 4.
  const auto& m = rows[0].metrics;
  EXPECT_EQ(m.at("bobs"), 2.0);
  EXPECT_DOUBLE_EQ(m.at("bob_mean_normalized_length"), 1.375);
  EXPECT_DOUBLE_EQ(m.at("bob_best_normalized_length"), 1.25);
  EXPECT_DOUBLE_EQ(m.at("bob_mean_bob_beats_or_ties"), 0.5);
  EXPECT_DOUBLE_EQ(m.at("bob_best_bob_beats_or_ties"), 0.75);
  EXPECT_DOUBLE_EQ(m.at("bob_mean_alice_beats_bob"), 0.0);  // missing counts as 0 in the mean
  EXPECT_FALSE(m.contains("bob_best_alice_beats_bob"));
  EXPECT_EQ(rows[1].metrics.at("bobs"), 1.0);
  EXPECT_DOUBLE_EQ(rows[1].metrics.at("bob_best_alice_beats_bob"), 1.0);
  EXPECT_EQ(rows[2].metrics.size(), 2u);  // a Bob's own metrics only
}

// What `tells local` does: jobs added a few at a time as they finish, in whatever order
// (a Bob may come before her Alice), give the rows of one build over the whole reply
// (in the order added).
TEST(ResultRows, BuiltJobByJobInAnyOrderTheyAreTheRowsOfOneBuild) {
  const v1::ResultsReply sweep = Sweep();
  const auto whole = BuildRows(sweep);
  const std::vector<int> order = {2, 0, 5, 1, 3, 6, 4};  // indices into the reply
  RowBuilder b;
  for (int i : order) b.Add(sweep.jobs(i));
  EXPECT_EQ(b.size(), 7u);
  const auto rows = b.Take();
  EXPECT_EQ(b.size(), 0u);
  ASSERT_EQ(rows.size(), 7u);
  for (size_t k = 0; k < order.size(); ++k) {
    EXPECT_EQ(rows[k].fields, whole[static_cast<size_t>(order[k])].fields) << "row " << k;
    EXPECT_EQ(rows[k].metrics, whole[static_cast<size_t>(order[k])].metrics) << "row " << k;
  }
}

// A default grouping never averages over what the sweep varied: a base policy or
// info_in_return that differs between Alices joins the group-by, after the regulariser.
TEST(ResultRows, ADefaultGroupingAlsoSplitsByTheConfigTheSweepVaried) {
  const nlohmann::json prior = {{"role", "alice"}, {"regularizer", "action"}, {"beta", 0.025}, {"seed", 1}};
  nlohmann::json posterior = prior;
  posterior["base_policy"] = "posterior";
  v1::ResultsReply r;
  *r.add_jobs() = Job(1, "alice", 0, prior, {{"i_action_bits", 1.0}});
  *r.add_jobs() = Job(2, "alice", 0, posterior, {{"i_action_bits", 0.5}});
  *r.add_jobs() = Job(3, "bob", 2, {{"role", "bob"}, {"seed", 1}}, {{"normalized_length", 1.0}});
  const auto rows = BuildRows(r);
  EXPECT_EQ(rows[0].fields.at("base_policy"), "prior");      // the job's default
  EXPECT_EQ(rows[2].fields.at("base_policy"), "posterior");  // her Alice's
  const std::vector<std::string> by = {"role", "regularizer", "beta"};
  EXPECT_EQ(WithVaryingConfig(rows, by),
            (std::vector<std::string>{"role", "regularizer", "base_policy", "beta"}));
  const auto groups = GroupRows(rows, WithVaryingConfig(rows, by));
  ASSERT_EQ(groups.size(), 3u);  // the Bob, and one group per base policy
  for (const auto& g : groups) EXPECT_EQ(g.n, 1);
  // Nothing varied: the grouping is what was asked for. A field asked for stays where it is.
  EXPECT_EQ(WithVaryingConfig(BuildRows(Sweep()), by),
            (std::vector<std::string>{"role", "regularizer", "beta"}));
  EXPECT_EQ(WithVaryingConfig(rows, {"base_policy", "beta"}),
            (std::vector<std::string>{"base_policy", "beta"}));
  // Rows show the base policy only when an Alice used the posterior one.
  std::ostringstream with, without;
  PrintRows(rows, "csv", with);
  PrintRows(BuildRows(Sweep()), "csv", without);
  EXPECT_EQ(with.str().substr(0, with.str().find('\n')).find("job,role,regularizer,beta,base_policy,seed"),
            0u);
  EXPECT_EQ(without.str().find("base_policy"), std::string::npos);
}

// The key-and-door sweep varies info_in_return: every row says which it was run with,
// and JSON gives each field its type, per job and per group.
TEST(ResultRows, RowsCarryWhatTheSweepVariedAndJsonGivesTypes) {
  v1::ResultsReply r;
  const nlohmann::json local = {
      {"role", "alice"}, {"game", "keydoor"}, {"beta", -0.25}, {"seed", 1}, {"info_in_return", false}};
  nlohmann::json in_return = local;
  in_return["info_in_return"] = true;
  *r.add_jobs() = Job(1, "alice", 0, local, {{"master_key_rate", 0.5}});
  *r.add_jobs() = Job(2, "alice", 0, in_return, {{"master_key_rate", 0.0}});
  *r.add_jobs() = Job(3, "bob", 1, {{"role", "bob"}, {"game", "keydoor"}, {"seed", 1}, {"steps", 500}},
                      {{"normalized_length", 1.0}});
  *r.add_jobs() =
      Job(4, "bob", 2, {{"role", "bob"}, {"game", "keydoor"}, {"seed", 1}}, {{"normalized_length", 2.0}});
  const auto rows = BuildRows(r);
  EXPECT_EQ(VaryingFields(rows), (std::vector<std::string>{"steps", "info_in_return"}));
  EXPECT_EQ(rows[2].field("info_in_return"), "false");  // his Alice's
  EXPECT_EQ(rows[3].field("steps"), "200000");          // the schema's default for a Bob
  std::ostringstream csv, json, grouped;
  PrintRows(rows, "csv", csv);
  EXPECT_EQ(
      csv.str().substr(0, csv.str().find('\n')).find("job,role,regularizer,beta,steps,info_in_return,seed"),
      0u)
      << csv.str();
  PrintRows(rows, "json", json);
  const auto parsed = nlohmann::json::parse(json.str());
  EXPECT_EQ(parsed[0]["info_in_return"], false);
  EXPECT_EQ(parsed[0]["beta"], -0.25);
  EXPECT_EQ(parsed[0]["seed"], 1);
  EXPECT_EQ(parsed[2]["alice_job"], 1);
  EXPECT_EQ(parsed[2]["steps"], 500);
  PrintGroups(GroupRows(rows, {"role", "info_in_return", "beta"}), {"role", "info_in_return", "beta"}, "json",
              grouped);
  const auto groups = nlohmann::json::parse(grouped.str());
  ASSERT_EQ(groups.size(), 4u);
  EXPECT_EQ(groups[0]["role"], "alice");
  EXPECT_EQ(groups[0]["info_in_return"], false);
  EXPECT_EQ(groups[0]["beta"], -0.25);
  EXPECT_EQ(groups[0]["n"], 1);
}

TEST(ResultRows, NumbersArePrintedAsPrintfsG) {
  std::vector<double> values = {0.0,       -0.0,     1.0,       -1.0,     0.1,    1.0 / 3.0,
                                2.0 / 3.0, 123456.0, 1234567.0, 1e-5,     1.5e-4, 9.9999995,
                                99999.95,  1e300,    -2.5e-308, 4.9e-324, 0.025,  18000.0};
  values.push_back(std::numeric_limits<double>::infinity());
  values.push_back(-std::numeric_limits<double>::infinity());
  values.push_back(std::numeric_limits<double>::quiet_NaN());
  for (int i = 0; i < 2000; ++i) values.push_back(std::ldexp(std::sin(i * 0.7) * 7.0, (i % 80) - 40));
  for (int digits : {kCsvDigits, kTableDigits, 1, 17}) {
    for (double v : values) {
      char want[64];
      std::snprintf(want, sizeof want, "%.*g", digits, v);
      EXPECT_EQ(FormatNumber(v, digits), want) << v << " with " << digits << " digits";
    }
  }
}

// A row's fields share one string: setting one, longer or shorter, in any order, leaves
// every other as it was; a name that is no column is an error, not a field.
TEST(ResultRows, EachFieldOfARowIsItsOwnWhateverIsSetAroundIt) {
  RowFields f;
  const size_t beta = *ColumnOf("beta"), last = RowColumns().size() - 1;
  f.set(beta, "0.025");
  f.set(kJobColumn, "7");
  f.set(last, "end");
  f.set(kRoleColumn, "observer");
  f.set(kJobColumn, "1234567");  // longer
  f.set(kRoleColumn, "bob");     // shorter
  f.set(beta, "");
  f.set(beta, "-0.5");
  for (size_t c = 0; c < RowColumns().size(); ++c) {
    const std::string_view want = c == kJobColumn    ? "1234567"
                                  : c == kRoleColumn ? "bob"
                                  : c == beta        ? "-0.5"
                                  : c == last        ? "end"
                                                     : "";
    EXPECT_EQ(f[c], want) << RowColumns()[c];
  }
  EXPECT_EQ(f.at("beta"), "-0.5");
  EXPECT_THROW(f.at("no_such_field"), std::out_of_range);
  RowFields g;
  EXPECT_FALSE(f == g);
  for (size_t c = 0; c < RowColumns().size(); ++c) g.set(c, f[c]);
  EXPECT_TRUE(f == g);
}

// Metrics stay in name order whatever order they are set in; setting one again replaces it.
TEST(ResultRows, MetricsAreInNameOrderAndSetOnce) {
  Metrics m;
  m.Assign(std::map<std::string, double>{{"b", 2.0}, {"a", 1.0}});
  m.set("c", 3.0);
  m.set("a_", 1.5);
  m.set("b", 20.0);
  std::vector<std::string> names;
  for (const auto& [name, value] : m) names.emplace_back(name);
  EXPECT_EQ(names, (std::vector<std::string>{"a", "a_", "b", "c"}));
  EXPECT_EQ(m.at("b"), 20.0);
  EXPECT_EQ(m.size(), 4u);
  EXPECT_EQ(m.find("d"), nullptr);
  EXPECT_THROW(m.at("d"), std::out_of_range);
}

}  // namespace
}  // namespace tells
