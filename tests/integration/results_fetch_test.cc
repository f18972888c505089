// How the CLI and the dashboard fetch a sweep's results from a real coordinator: page by
// page into rows, and while the sweep runs.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <string>
#include <vector>

#include "client/commands.h"
#include "client/connection.h"
#include "client/results.h"
#include "tells/v1/tells.grpc.pb.h"
#include "tests/integration/harness.h"

namespace tells::testing {
namespace {

// `tells local` gathers finished jobs' results while the sweep runs and fetches only the
// rest at its end: what it gathers must be exactly what one fetch at the end gives.
TEST(ResultsFetch, ResultsGatheredWhileASweepRunsAreWhatOneFetchGives) {
  Stack s("follow");
  s.StartCoordinator();
  s.StartWorker("w1", 2);
  ASSERT_EQ(
      s.Tells({"submit", s.Write("f.yaml", "name: f\ngame: nav5x5\nalice:\n  seeds: 60\n  steps: 20000\n")})
          .code,
      0);
  ConnectionOptions co;
  co.coordinator = s.address();
  Connection c(co, grpc::InsecureChannelCredentials());
  ResultsFollower follower(c, 1);
  // Some of the results while it runs (all of them, on a machine fast enough).
  ASSERT_TRUE(WaitFor(
      [&] {
        EXPECT_TRUE(follower.CatchUp().ok());
        return follower.held() >= 10;
      },
      std::chrono::seconds(60)));
  const size_t held = follower.held();
  EXPECT_LE(held, 60u);
  v1::ResultsReply whole;
  ASSERT_TRUE(WaitFor(
      [&] {
        EXPECT_TRUE(FetchResults(c, "f", &whole).ok());
        return whole.sweep().state() == v1::SWEEP_STATE_DONE;
      },
      std::chrono::seconds(120)));
  std::vector<JobResult> gathered;
  ASSERT_TRUE(follower.Finish(&gathered).ok());
  const std::vector<JobResult> rows = BuildRows(whole);
  ASSERT_EQ(gathered.size(), 60u);
  ASSERT_EQ(rows.size(), 60u);
  for (size_t i = 0; i < 60; ++i) {
    EXPECT_EQ(gathered[i].fields.at("job"), std::to_string(i + 1));
    EXPECT_EQ(gathered[i].fields.at("state"), "done");
    EXPECT_EQ(gathered[i].metrics.size(), whole.jobs(static_cast<int>(i)).metrics().size());
    EXPECT_FALSE(gathered[i].metrics.empty());
    EXPECT_EQ(gathered[i].fields, rows[i].fields)
        << "job " << i + 1 << "; " << held << " were held before the end";
    EXPECT_EQ(gathered[i].metrics, rows[i].metrics) << "job " << i + 1;
  }
  EXPECT_EQ(follower.held(), 0u);  // handed over
}

// Rows fetched page by page (each page's rows built while the next is asked for) are the
// rows of one reply, whatever the page size; a sweep that is not there is NOT_FOUND.
TEST(ResultsFetch, RowsFetchedPageByPageAreTheRowsOfOneReply) {
  Stack s("pages");
  s.StartCoordinator();
  s.StartWorker("w1", 2);
  const std::string sweep =
      "name: p\ngame: nav5x5\nalice:\n  beta: [0.025, -0.025]\n  seeds: 6\n  steps: 5000\n"
      "bob:\n  per_alice: 1\n  steps: 5000\n  eval_episodes: 200\n";
  ASSERT_EQ(s.Tells({"submit", "--wait", s.Write("p.yaml", sweep)}).code, 0);
  ConnectionOptions co;
  co.coordinator = s.address();
  Connection c(co, grpc::InsecureChannelCredentials());
  v1::ResultsReply whole;
  ASSERT_TRUE(FetchResults(c, "p", &whole).ok());
  ASSERT_EQ(whole.jobs_size(), 24);
  const std::vector<JobResult> expected = BuildRows(whole);
  for (const int page : {1, 5, 24, 1000}) {
    std::vector<JobResult> rows;
    v1::SweepSummary summary;
    ASSERT_TRUE(FetchRows(c, "p", &rows, &summary, 30, page).ok()) << "pages of " << page;
    ASSERT_EQ(rows.size(), expected.size()) << "pages of " << page;
    for (size_t i = 0; i < rows.size(); ++i) {
      EXPECT_EQ(rows[i].fields, expected[i].fields) << "pages of " << page << ", row " << i;
      EXPECT_EQ(rows[i].metrics, expected[i].metrics) << "pages of " << page << ", row " << i;
    }
    EXPECT_EQ(summary.id(), 1);
    EXPECT_EQ(summary.name(), "p");
    EXPECT_EQ(summary.counts().done(), 24);
  }
  // An Alice's row carries her Bob's summary, though he came on a later page.
  std::vector<JobResult> rows;
  ASSERT_TRUE(FetchRows(c, "1", &rows, nullptr, 30, 1).ok());
  EXPECT_TRUE(rows.front().metrics.contains("bob_mean_normalized_length"));
  EXPECT_EQ(FetchRows(c, "nope", &rows).error_code(), grpc::StatusCode::NOT_FOUND);
}

}  // namespace
}  // namespace tells::testing
