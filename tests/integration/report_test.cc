// deploy/sweeps/quick.yaml through `tells local` and the report: the files exist, the
// images are valid PNG/SVG of the expected size, the summary has every expected row.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <thread>
#include <vector>

#include "tests/integration/harness.h"

namespace tells::testing {
namespace {

namespace fs = std::filesystem;

// Width and height from a PNG's IHDR chunk, or {0, 0} if the file is not a PNG.
std::pair<uint32_t, uint32_t> PngSize(const std::string& b) {
  if (b.size() < 24 || b.compare(0, 8, "\x89PNG\r\n\x1a\n") != 0 || b.compare(12, 4, "IHDR") != 0)
    return {0, 0};
  auto be32 = [&](size_t o) {
    return (uint32_t(uint8_t(b[o])) << 24) | (uint32_t(uint8_t(b[o + 1])) << 16) |
           (uint32_t(uint8_t(b[o + 2])) << 8) | uint32_t(uint8_t(b[o + 3]));
  };
  return {be32(16), be32(20)};
}

TEST(Report, QuickSweepThroughLocalAndReport) {
  Stack s("report");
  const std::string out = s.dir() + "/report";
  const auto r = s.Tells({"local", TELLS_SOURCE_DIR "/deploy/sweeps/quick.yaml", "--workers", "2", "--db",
                          s.dir() + "/quick.db", "--report", out});
  ASSERT_EQ(r.code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("sweep 1 'quick-nav'"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("sweep 2 'quick-keydoor'"), std::string::npos) << r.out;

  const std::map<std::string, std::pair<uint32_t, uint32_t>> figures = {{"fig1_policies", {1560, 640}},
                                                                        {"fig2_best", {2080, 720}},
                                                                        {"fig2_mean", {2080, 720}},
                                                                        {"fig3_keydoor", {1400, 560}},
                                                                        {"fig4_observer", {2080, 760}}};
  for (const auto& [name, size] : figures) {
    EXPECT_EQ(PngSize(Slurp(fs::path(out) / (name + ".png"))), size) << name;
    const std::string svg = Slurp(fs::path(out) / (name + ".svg"));
    EXPECT_EQ(svg.rfind("<?xml", 0), 0u) << name;
    EXPECT_NE(svg.find("<svg"), std::string::npos) << name;
    EXPECT_NE(svg.find("width=\"" + std::to_string(size.first)), std::string::npos) << name;
    EXPECT_NE(svg.find("</svg>"), std::string::npos) << name;
  }

  // One summary row per game, regulariser, info_in_return and beta.
  const std::string csv = Slurp(fs::path(out) / "summary.csv");
  for (const char* row :
       {"nav5x5,action,true,0.025,2,", "nav5x5,action,true,0,2,", "nav5x5,action,true,-0.025,2,",
        "nav5x5,state,true,0.025,2,", "nav5x5,state,true,0,2,", "nav5x5,state,true,-0.025,2,",
        "keydoor,action,true,0.25,2,", "keydoor,action,true,0,2,", "keydoor,action,true,-0.25,2,",
        "keydoor,action,false,0.25,2,", "keydoor,action,false,0,2,", "keydoor,action,false,-0.25,2,"}) {
    EXPECT_NE(csv.find(std::string("\n") + row), std::string::npos) << row << "\n" << csv;
  }
  // The observer's table: one row per group too, each with the Bayes and oracle Bobs.
  const std::string observer = Slurp(fs::path(out) / "observer.csv");
  EXPECT_NE(observer.find("bayes_normalized_length_mean"), std::string::npos) << observer;
  EXPECT_NE(observer.find("\nnav5x5,state,true,-0.025,2,"), std::string::npos) << observer;
  EXPECT_NE(observer.find("\nkeydoor,action,false,0.25,2,"), std::string::npos) << observer;
  const std::string md = Slurp(fs::path(out) / "summary.md");
  EXPECT_NE(md.find("| nav5x5 | action | yes | +0.025 | 2 |"), std::string::npos) << md;
  EXPECT_NE(md.find("## The paper's claims"), std::string::npos);
  for (const char* claim :
       {"action information orders with beta", "state information orders with beta",
        "signals the goal with her first move", "hiding makes Bob slower than sharing",
        "hiding raises how often Alice beats Bob", "about half of the hiding Alices take the master key",
        "Bob beats or ties ~100%", "against master-key Alices",
        "hiding Alices reveal their goal to the ideal observer later",
        "the Bayes Bob is slower against hiding Alices", "master-key Alices keep the observer below 90%"}) {
    EXPECT_NE(md.find(claim), std::string::npos) << claim;
  }
  EXPECT_EQ(md.find("nan"), std::string::npos) << md;
  // Two Alices a group, trained for less than the paper's budgets: no claim is judged,
  // each says why.
  size_t small = 0;
  for (size_t at = md.find("**cannot judge**: too small a sweep (2 Alices a group"); at != std::string::npos;
       at = md.find("**cannot judge**", at + 1)) {
    ++small;
  }
  EXPECT_GE(small, 14u) << md;
  EXPECT_EQ(md.find("**reproduced**"), std::string::npos) << md;
  EXPECT_EQ(md.find("**not reproduced**"), std::string::npos) << md;
}

// A sweep of `seeds` short action-information Alices, written into the stack's directory.
std::string TinySweep(Stack& s, int seeds) {
  return s.Write("tiny.yaml",
                 "name: tiny\ngame: nav5x5\nalice:\n  regularizer: action\n  beta: 0.025\n"
                 "  seeds: " +
                     std::to_string(seeds) + "\n  steps: 2000\n");
}

// The stack of `tells local` talks over a Unix socket beside its logs, or over loopback
// TCP when that path is too long for a socket address (108 bytes on Linux); either way
// the sweep runs to the end and every result is printed. By default it is one worker
// with a slot per core; --workers N shares the cores out among N.
TEST(Local, RunsOnAUnixSocketOrOnLoopbackWhenThePathIsTooLong) {
  Stack s("local");
  const std::string sweep = TinySweep(s, 4);
  const std::string deep = s.dir() + "/" + std::string(60, 'd') + "/" + std::string(60, 'e');
  fs::create_directories(deep);
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  auto plural = [](int k, const char* what) { return std::to_string(k) + " " + what + (k == 1 ? "" : "s"); };
  struct Case {
    std::string db;
    std::vector<std::string> flags;
    std::string says;
  };
  for (const Case& c : {Case{s.dir() + "/short.db",
                             {},
                             "coordinator on unix:" + s.dir() + "/short.db.logs/coordinator.sock, " +
                                 plural(1, "worker") + " of " + plural(cores, "slot")},
                        Case{deep + "/long.db", {"--workers", "2"}, "coordinator on 127.0.0.1:"}}) {
    std::vector<std::string> args = {"local", sweep, "--db", c.db, "--group-by", "", "--format", "csv"};
    args.insert(args.end(), c.flags.begin(), c.flags.end());
    const auto r = s.Tells(args);
    ASSERT_EQ(r.code, 0) << r.out << r.err;
    EXPECT_NE(r.out.find(c.says), std::string::npos) << c.says << "\n" << r.out;
    if (!c.flags.empty()) {
      EXPECT_NE(r.out.find(", 2 workers of "), std::string::npos) << r.out;
    }
    for (int job = 1; job <= 4; ++job) {  // one CSV row per job: "N,alice,action,0.025,N,,done,..."
      std::string row = "\n";
      row += std::to_string(job) + ",alice,action,0.025," + std::to_string(job) + ",,done,";
      EXPECT_NE(r.out.find(row), std::string::npos) << row << r.out;
    }
    EXPECT_EQ(Query(c.db, "SELECT COUNT(*) FROM jobs WHERE state = 4"), std::vector<std::string>{"4"});
    EXPECT_FALSE(fs::exists(c.db + ".logs/coordinator.sock")) << "the socket outlives the coordinator";
  }
  // Two workers, as asked for, each with its log. (Not both in the coordinator's log: one
  // of them may run all four short jobs before the other has registered.)
  for (const char* w : {"/long.db.logs/worker0.log", "/long.db.logs/worker1.log"}) {
    EXPECT_TRUE(fs::exists(deep + w)) << w;
  }
  const std::string log = Slurp(deep + "/long.db.logs/coordinator.log");
  EXPECT_TRUE(log.find("worker local0-") != std::string::npos ||
              log.find("worker local1-") != std::string::npos)
      << log;
}

// tells local's default grouping splits what the sweep varied beyond it (here the base
// policy) instead of averaging over it; a --group-by given is taken as it is.
TEST(Local, TheDefaultGroupingAlsoSplitsByABasePolicyTheSweepVaries) {
  Stack s("local-base");
  const std::string sweep = s.Write("base.yaml",
                                    "name: base\ngame: nav5x5\nalice:\n  beta: 0.025\n"
                                    "  base_policy: [prior, posterior]\n  seeds: 2\n  steps: 2000\n");
  const std::string db = s.dir() + "/base.db";
  const auto grouped = s.Tells({"local", sweep, "--db", db, "--format", "csv"});
  ASSERT_EQ(grouped.code, 0) << grouped.out << grouped.err;
  EXPECT_NE(grouped.out.find("\nrole,regularizer,base_policy,beta,n,"), std::string::npos) << grouped.out;
  EXPECT_NE(grouped.out.find("\nalice,action,prior,0.025,2,"), std::string::npos) << grouped.out;
  EXPECT_NE(grouped.out.find("\nalice,action,posterior,0.025,2,"), std::string::npos) << grouped.out;
  const auto as_asked = s.Tells({"local", sweep, "--db", db, "--format", "csv", "--group-by", "role,beta"});
  ASSERT_EQ(as_asked.code, 0) << as_asked.out << as_asked.err;
  EXPECT_NE(as_asked.out.find("\nrole,beta,n,"), std::string::npos) << as_asked.out;
  EXPECT_NE(as_asked.out.find("\nalice,0.025,4,"), std::string::npos) << as_asked.out;
}

// A mistyped --group-by is refused before anything starts (it used to be found only
// after the whole sweep had run): no coordinator, no database, no logs.
TEST(Local, AnUnknownGroupByFieldIsRefusedBeforeTheStackStarts) {
  Stack s("local-groupby");
  const std::string sweep = TinySweep(s, 2);
  const std::string db = s.dir() + "/never.db";
  const auto r = s.Tells({"local", sweep, "--db", db, "--group-by", "role,betta"});
  EXPECT_EQ(r.code, 2) << r.out << r.err;
  EXPECT_NE(r.err.find("--group-by: unknown field 'betta'"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(db)) << "the coordinator was started";
  EXPECT_FALSE(fs::exists(db + ".logs")) << "the stack was started";
}

// Whether any running process has `text` in its command line.
bool AnyProcessMentions(const std::string& text) {
  for (const auto& e : fs::directory_iterator("/proc")) {
    std::string cmdline = Slurp((e.path() / "cmdline").string());
    std::replace(cmdline.begin(), cmdline.end(), '\0', ' ');
    if (cmdline.find(text) != std::string::npos) return true;
  }
  return false;
}

// A worker program that cannot be started ends `tells local` with the reason, and the
// coordinator it had started is stopped. (A failed start is pid -1, which, kept among
// the workers, would have had SIGTERM sent to every process there is.)
TEST(Local, AWorkerProgramThatCannotStartStopsTheStackWithTheReason) {
  Stack s("local-noworker");
  const fs::path bin = fs::canonical(s.dir()) / "bin";
  fs::create_directories(bin);
  fs::copy_file(TELLS_CLI_BIN, bin / "tells");
  fs::create_symlink(TELLS_COORDINATOR_BIN, bin / "tells-coordinator");
  s.Write("bin/tells-worker", "#!/bin/sh\n");  // not executable
  const std::string db = s.dir() + "/noworker.db";
  const auto r = s.Tells({"local", TinySweep(s, 2), "--db", db}, {}, (bin / "tells").string());
  EXPECT_EQ(r.code, 1) << r.out << r.err;
  EXPECT_NE(r.err.find("cannot start " + (bin / "tells-worker").string() + ": Permission denied"),
            std::string::npos)
      << r.err;
  EXPECT_TRUE(WaitFor([&] { return !AnyProcessMentions(db); }, std::chrono::seconds(5)))
      << "the coordinator was left running";
}

}  // namespace
}  // namespace tells::testing
