// tells-worker: runs training jobs.
//
//   tells-worker once JOB.json [--out RESULT.json]   one job, no coordinator
//
// Exit codes: 0 ok, 1 the job failed, 2 bad usage or bad input.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>

#include "CLI/CLI.hpp"
#include "worker/job/job.h"

namespace {

int RunOnce(const std::string& job_path, const std::string& out_path) {
  auto job = tells::ParseJobFile(job_path);
  if (!job.ok()) {
    std::cerr << "tells-worker: " << job.status().message() << "\n";
    return 2;
  }
  auto result = tells::RunJob(*job);
  if (!result.ok()) {
    std::cerr << "tells-worker: job " << job_path << " failed: " << result.status().message() << "\n";
    return 1;
  }
  if (out_path.empty() || out_path == "-") {
    std::cout << *result;
    return std::cout.good() ? 0 : 1;
  }
  // Write to a temporary name and rename, so a crash never leaves half a result.
  const std::string tmp = out_path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << *result;
    out.flush();
    if (!out) {
      std::cerr << "tells-worker: cannot write " << tmp << "\n";
      std::filesystem::remove(tmp);
      return 1;
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, out_path, ec);
  if (ec) {
    std::cerr << "tells-worker: cannot rename " << tmp << " to " << out_path << ": " << ec.message() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"tells-worker: trains Alice and Bob jobs"};
  app.require_subcommand(1);
  std::string job_path;
  std::string out_path;
  auto* once = app.add_subcommand("once", "run one job JSON file with no coordinator");
  once->add_option("job", job_path, "job JSON file")->required();
  once->add_option("--out", out_path, "result file (default: standard output)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (once->parsed()) return RunOnce(job_path, out_path);
  return 2;
}
