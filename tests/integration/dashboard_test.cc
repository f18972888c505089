// `tells dashboard` against a real coordinator with the quick sweeps finished: every
// number its JSON API gives is what `tells results`, `tells curves`, `tells policy` and
// `tells report` print, and bad paths, tokens and a lost coordinator get clear answers.
#include <gtest/gtest.h>
#include <httplib.h>

#include <fstream>
#include <regex>
#include <sstream>
#include <string>

#include "client/process.h"
#include "nlohmann/json.hpp"
#include "tests/integration/harness.h"

namespace tells::testing {
namespace {

using json = nlohmann::json;

// A running `tells dashboard` process and an HTTP client of it.
class Dashboard {
 public:
  Dashboard(const Stack& s, const std::vector<std::string>& extra = {}) : log_(s.dir() + "/dashboard.log") {
    std::vector<std::string> argv = {TELLS_CLI_BIN, "--coordinator", s.address()};
    argv.insert(argv.end(), extra.begin(), extra.end());
    argv.insert(argv.end(), {"dashboard", "--listen", "127.0.0.1:0"});
    pid_ = Spawn(argv, log_);
    const std::regex url("serving http://127\\.0\\.0\\.1:([0-9]+)/");
    std::smatch m;
    const bool up = WaitFor(
        [&] {
          const std::string text = Slurp(log_);
          return std::regex_search(text, m, url) && (port_ = std::stoi(m[1])) > 0;
        },
        std::chrono::seconds(10));
    EXPECT_TRUE(up) << Slurp(log_);
  }
  ~Dashboard() { Stop(pid_, 5000); }
  httplib::Result Get(const std::string& path, const std::string& token = "") const {
    httplib::Client c("127.0.0.1", port_);
    c.set_read_timeout(120);
    httplib::Headers h;
    if (!token.empty()) h.emplace("Authorization", "Bearer " + token);
    return c.Get(path, h);
  }
  httplib::Result Post(const std::string& path, const httplib::Headers& h) const {
    httplib::Client c("127.0.0.1", port_);
    return c.Post(path, h, "", "text/plain");
  }
  std::string log() const { return Slurp(log_); }

 private:
  std::string log_;
  pid_t pid_ = -1;
  int port_ = 0;
};

class DashboardTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    stack_ = new Stack("dashboard");
    stack_->StartCoordinator();
    stack_->StartWorker("w", 2);
    const auto r = stack_->Tells({"submit", "--wait", TELLS_SOURCE_DIR "/deploy/sweeps/quick.yaml"});
    ASSERT_EQ(r.code, 0) << r.out << r.err;
    board_ = new Dashboard(*stack_);
  }
  static void TearDownTestSuite() {
    delete board_;
    delete stack_;
  }
  static std::string Cli(const std::vector<std::string>& args) {
    const auto r = stack_->Tells(args);
    EXPECT_EQ(r.code, 0) << r.err;
    return r.out;
  }
  static json Api(const std::string& path) {
    auto res = board_->Get(path);
    EXPECT_TRUE(res) << path;
    if (!res) return json();
    EXPECT_EQ(res->status, 200) << path << ": " << res->body;
    return json::parse(res->body, nullptr, false);
  }
  static Stack* stack_;
  static Dashboard* board_;
};
Stack* DashboardTest::stack_ = nullptr;
Dashboard* DashboardTest::board_ = nullptr;

TEST_F(DashboardTest, ResultsAreWhatTellsResultsPrintsByteForByte) {
  for (const std::string sweep : {"1", "2", "quick-nav"}) {
    EXPECT_EQ(board_->Get("/api/v1/sweeps/" + sweep + "/results")->body,
              Cli({"results", sweep, "--format", "json"}));
    EXPECT_EQ(board_->Get("/api/v1/sweeps/" + sweep + "/results?format=csv")->body,
              Cli({"results", sweep, "--format", "csv"}));
    EXPECT_EQ(board_->Get("/api/v1/sweeps/" + sweep + "/results?group_by=role,regularizer,beta")->body,
              Cli({"results", sweep, "--group-by", "role,regularizer,beta", "--format", "json"}));
  }
  // "auto" groups as `tells local` does: by what the sweep varies too (keydoor: info_in_return).
  const json groups = Api("/api/v1/sweeps/2/results?group_by=auto");
  EXPECT_EQ(groups.dump(), json::parse(Cli({"results", "2", "--group-by",
                                            "role,regularizer,info_in_return,beta", "--format", "json"}))
                               .dump());
}

TEST_F(DashboardTest, SweepsAndWorkersAreTheCoordinatorsOwn) {
  const json sweeps = Api("/api/v1/sweeps");
  ASSERT_EQ(sweeps.size(), 2u);
  EXPECT_EQ(sweeps[0]["name"], "quick-nav");
  EXPECT_EQ(sweeps[0]["state"], "done");
  EXPECT_EQ(sweeps[0]["counts"]["done"], 84 - 36);
  EXPECT_EQ(sweeps[1]["counts"]["total"], 36);
  EXPECT_EQ(Api("/api/v1/sweeps/quick-keydoor")["id"], 2);
  const json workers = Api("/api/v1/workers");
  ASSERT_EQ(workers.size(), 1u);
  EXPECT_EQ(workers[0]["name"], "w");
  EXPECT_EQ(workers[0]["slots"], 2);
  EXPECT_EQ(workers[0]["completed"], 84);
}

TEST_F(DashboardTest, CurvesPolicyAndJobRowsAreTheCliS) {
  EXPECT_EQ(Api("/api/v1/jobs/1/curves").dump(),
            json::parse(Cli({"curves", "1", "--format", "json"})).dump());
  const json policy = Api("/api/v1/sweeps/1/jobs/1/policy");
  const json cli = json::parse(Cli({"policy", "1", "--format", "json"}));
  EXPECT_EQ(policy["pi"], cli["pi"]);
  EXPECT_EQ(policy["digest"], cli["digest"]);
  ASSERT_EQ(policy["view"]["heat"].size(), 2u);  // a colour per goal and cell
  EXPECT_EQ(policy["view"]["heat"][0].size(), 25u);
  EXPECT_EQ(policy["view"]["regularizer"], "action");
  // Her row, her Bobs and her observer: the rows `tells results` prints for them.
  const json rows = json::parse(Cli({"results", "1", "--format", "json"}));
  const json job = Api("/api/v1/sweeps/1/jobs/1");
  EXPECT_EQ(job["job"]["metrics"], rows[0]["metrics"]);
  ASSERT_EQ(job["bobs"].size(), 2u);
  ASSERT_EQ(job["observers"].size(), 1u);
  for (const auto& b : job["bobs"]) {
    EXPECT_EQ(b["alice_job"], 1);
    EXPECT_EQ(b["metrics"], rows[b["job"].get<int>() - 1]["metrics"]);
  }
}

// The summary's claims lines: "- <statement>: **<verdict>**...".
std::vector<std::string> SummaryClaims(const std::string& md) {
  std::vector<std::string> out;
  std::istringstream lines(md);
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind("- ", 0) == 0 && line.find(": **") != std::string::npos) out.push_back(line);
  }
  return out;
}

TEST_F(DashboardTest, ClaimsAndTheirVerdictsAreTellsReportS) {
  const std::string out = stack_->dir() + "/report";
  Cli({"report", "1", "2", "--out", out});
  const std::vector<std::string> lines = SummaryClaims(Slurp(out + "/summary.md"));
  const json report = Api("/api/v1/report?sweeps=1,2");
  ASSERT_EQ(report["claims"].size(), lines.size());
  ASSERT_GT(lines.size(), 10u);
  for (size_t i = 0; i < lines.size(); ++i) {
    const json& c = report["claims"][i];
    const std::string statement =
        (c["beyond_paper"] == true ? "beyond the paper: " : "") + c["statement"].get<std::string>();
    EXPECT_EQ(lines[i].find("- " + statement + ": **" + c["verdict"].get<std::string>() + "**"), 0u)
        << lines[i] << "\n"
        << c.dump();
  }
  // Figure 2: a line per Alice with Bobs, in a panel per game and regulariser.
  ASSERT_EQ(report["figure2"].size(), 4u);  // nav action, nav state, keydoor, keydoor (local)
  for (const auto& panel : report["figure2"]) {
    ASSERT_EQ(panel["step"].size(), 201u);  // the grid the panel's lines share
    for (const auto& a : panel["alices"]) {
      EXPECT_EQ(a["best"]["normalized_length"].size(), 201u);
      EXPECT_EQ(a["mean"]["alice_beats_bob"].size(), 201u);
    }
  }
  EXPECT_EQ(report["figure3"]["lines"].size(), 6u);  // keydoor: 3 betas x info_in_return
}

TEST_F(DashboardTest, UnknownPathsAndBadInputGetAClearAnswer) {
  auto r = board_->Get("/api/v1/sweeps/no-such-sweep");
  EXPECT_EQ(r->status, 404);
  EXPECT_NE(r->body.find("no-such-sweep"), std::string::npos) << r->body;
  r = board_->Get("/api/v1/jobs/99999/curves");
  EXPECT_EQ(r->status, 404) << r->body;
  r = board_->Get("/api/v1/jobs/abc/curves");
  EXPECT_EQ(r->status, 404) << r->body;
  r = board_->Get("/api/v1/sweeps/1/jobs/13/policy");  // a Bob
  EXPECT_EQ(r->status, 404) << r->body;
  r = board_->Get("/api/v1/sweeps/2/jobs/1/policy");  // an Alice, but of the other sweep
  EXPECT_EQ(r->status, 404) << r->body;
  EXPECT_NE(r->body.find("job 1 is not in sweep 2"), std::string::npos) << r->body;
  r = board_->Get("/api/v1/sweeps/1/jobs/99999/policy");
  EXPECT_EQ(r->status, 404) << r->body;
  r = board_->Get("/api/v1/nothing/here");
  EXPECT_EQ(r->status, 404);
  EXPECT_NE(r->body.find("no such API path"), std::string::npos);
  r = board_->Get("/no-such-page");
  EXPECT_EQ(r->status, 404);
  EXPECT_NE(r->body.find("no page /no-such-page"), std::string::npos) << r->body;
  r = board_->Get("/%3Cscript%3Ealert(1)%3C/script%3E");
  EXPECT_EQ(r->body.find("<script>alert"), std::string::npos) << r->body;  // escaped
  EXPECT_NE(r->body.find("&lt;script&gt;alert(1)"), std::string::npos) << r->body;
  r = board_->Get("/api/v1/sweeps/1/results?group_by=nope");
  EXPECT_EQ(r->status, 400);
  EXPECT_NE(r->body.find("unknown field 'nope'"), std::string::npos) << r->body;
  r = board_->Get("/api/v1/sweeps/1/results?format=xml");
  EXPECT_EQ(r->status, 400);
  r = board_->Get("/api/v1/report");
  EXPECT_EQ(r->status, 400);
  // A cancel needs the header a page of another site cannot send.
  r = board_->Post("/api/v1/sweeps/1/cancel", {});
  EXPECT_EQ(r->status, 403);
  // Every page carries the policy that forbids inline scripts.
  r = board_->Get("/");
  EXPECT_EQ(r->status, 200);
  EXPECT_NE(r->get_header_value("Content-Security-Policy").find("script-src 'self'"), std::string::npos);
  EXPECT_EQ(board_->Get("/assets/uPlot.iife.min.js")->status, 200);
}

TEST(Dashboard, UsesTheBrowsersTokenAndSaysWhenTheCoordinatorIsDown) {
  Stack s("dashboard-auth");
  const std::string auth = s.Write("auth.txt", "client-token-123 client alice\nworker-token-456 worker\n");
  s.StartCoordinator({"--auth-file", auth});
  Dashboard board(s);
  auto r = board.Get("/api/v1/sweeps");
  EXPECT_EQ(r->status, 401) << r->body;
  EXPECT_NE(r->body.find("token"), std::string::npos) << r->body;
  r = board.Get("/api/v1/sweeps", "worker-token-456");
  EXPECT_EQ(r->status, 403) << r->body;
  r = board.Get("/api/v1/sweeps", "client-token-123");
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(r->body, "[]");
  EXPECT_EQ(board.log().find("client-token-123"), std::string::npos);  // never logged

  s.KillCoordinator(SIGKILL);
  r = board.Get("/api/v1/sweeps", "client-token-123");
  EXPECT_EQ(r->status, 503);
  EXPECT_NE(r->body.find("coordinator unreachable"), std::string::npos) << r->body;
  EXPECT_EQ(board.Get("/")->status, 200);  // the page itself still loads, to say so
}

TEST(Dashboard, TellsLocalServesItForTheRunsLifetime) {
  Stack s("dashboard-local");
  const std::string log = s.dir() + "/local.log";
  const pid_t local = Spawn({TELLS_CLI_BIN, "local", TELLS_SOURCE_DIR "/tests/browser/live.yaml", "--db",
                             s.dir() + "/local.db", "--dashboard", "127.0.0.1:0"},
                            log);
  const std::regex url("dashboard on http://127\\.0\\.0\\.1:([0-9]+)/");
  std::smatch m;
  int port = 0;
  ASSERT_TRUE(WaitFor(
      [&] {
        const std::string text = Slurp(log);
        return std::regex_search(text, m, url) && (port = std::stoi(m[1])) > 0;
      },
      std::chrono::seconds(20)))
      << Slurp(log);
  httplib::Client c("127.0.0.1", port);
  auto r = c.Get("/api/v1/sweeps");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  const json sweeps = json::parse(r->body);
  ASSERT_EQ(sweeps.size(), 1u);
  EXPECT_EQ(sweeps[0]["name"], "live");
  int status = 0;
  ASSERT_TRUE(WaitFor([&] { return Exited(local, &status); }, std::chrono::seconds(120))) << Slurp(log);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << Slurp(log);
  EXPECT_FALSE(c.Get("/api/v1/sweeps"));  // gone with the run
}

}  // namespace
}  // namespace tells::testing
