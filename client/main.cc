// tells: the command-line client of a tells coordinator.
//
// Exit codes: 0 ok, 1 the operation failed, 2 bad usage or bad input.
#include <cstdlib>
#include <iostream>

#include "CLI/CLI.hpp"
#include "client/commands.h"
#include "client/fields.h"
#include "client/report.h"
#include "common/base/process.h"
#include "common/base/strings.h"
#include "common/base/version.h"

int main(int argc, char** argv) {
  using namespace tells;
  SetUpProcess();
  CLI::App app{"tells: submit, watch and query information-regularisation sweeps"};
  app.require_subcommand(1);
  app.set_version_flag("--version", VersionText("tells"));
  ConnectionOptions co;
  if (const char* env = std::getenv("TELLS_COORDINATOR")) co.coordinator = env;
  if (const char* env = std::getenv("TELLS_TOKEN")) co.token = env;
  app.add_option("--coordinator", co.coordinator, "coordinator HOST:PORT (or TELLS_COORDINATOR)");
  app.add_option("--token", co.token, "bearer token (or TELLS_TOKEN)");
  app.add_option("--tls-ca", co.tls.ca, "use TLS, trusting this CA certificate (PEM)");
  app.add_option("--tls-cert", co.tls.cert, "client certificate (PEM), for a coordinator that asks for one");
  app.add_option("--tls-key", co.tls.key, "the client certificate's private key (PEM)");
  app.add_option("--timeout", co.timeout_s, "deadline of each call, in seconds")->check(CLI::Range(1, 3600));

  SubmitOptions submit;
  auto* c_submit = app.add_subcommand("submit", "submit a sweep file");
  c_submit->add_option("sweep", submit.file, "sweep YAML file")->required();
  c_submit->add_option("--priority", submit.priority, "higher runs first")->check(CLI::Range(-1000, 1000));
  c_submit->add_flag("--wait", submit.wait, "watch until the sweep ends");

  auto* c_list = app.add_subcommand("list", "list sweeps");
  std::string sweep;
  auto* c_status = app.add_subcommand("status", "a sweep's counts and its unfinished jobs");
  c_status->add_option("sweep", sweep, "sweep id or name")->required();
  auto* c_watch = app.add_subcommand("watch", "live progress until the sweep ends");
  c_watch->add_option("sweep", sweep, "sweep id or name")->required();
  auto* c_cancel = app.add_subcommand("cancel", "cancel a sweep (running jobs are stopped)");
  c_cancel->add_option("sweep", sweep, "sweep id or name")->required();

  std::string format = "table";
  std::string group_by;
  auto* c_results = app.add_subcommand("results", "metrics of a sweep's jobs");
  c_results->add_option("sweep", sweep, "sweep id or name")->required();
  c_results->add_option("--group-by", group_by, "aggregate over seeds, e.g. role,regularizer,beta");
  c_results->add_option("--format", format, "table, csv or json")
      ->check(CLI::IsMember({"table", "csv", "json"}));

  int64_t job = 0;
  std::string doc_format = "json";
  auto* c_curves = app.add_subcommand("curves", "a job's learning curves");
  c_curves->add_option("job", job, "job id")->required()->check(CLI::PositiveNumber);
  c_curves->add_option("--format", doc_format, "csv or json")->check(CLI::IsMember({"csv", "json"}));
  auto* c_policy = app.add_subcommand("policy", "an Alice job's frozen policy");
  c_policy->add_option("job", job, "job id")->required()->check(CLI::PositiveNumber);
  c_policy->add_option("--format", doc_format, "json or text")->check(CLI::IsMember({"json", "text"}));

  auto* c_workers = app.add_subcommand("workers", "workers known to the coordinator");
  bool all_workers = false;
  c_workers->add_flag("--all", all_workers, "also the workers it has forgotten (gone or lost for long)");
  int workers_limit = 0;
  c_workers
      ->add_option("--limit", workers_limit,
                   "with --all: the most recently registered forgotten workers to list (default 1000)")
      ->check(CLI::Range(1, 1000000));
  std::string report_dir;
  auto* c_report = app.add_subcommand("report", "figures and summary of a finished sweep");
  std::vector<std::string> report_sweeps;
  c_report->add_option("sweeps", report_sweeps, "sweep ids or names (one report over all)")->required();
  c_report->add_option("--out", report_dir, "directory for the figures and summary")->required();
  std::string out;
  auto* c_export = app.add_subcommand("export", "online backup of the coordinator's database");
  c_export->add_option("--out", out, "SQLite file to write")->required();

  std::string fields_format = "table";
  auto* c_fields = app.add_subcommand("fields", "every field a job or sweep can set: type, default, range");
  c_fields->add_option("--format", fields_format, "table or markdown")
      ->check(CLI::IsMember({"table", "markdown"}));

  LocalOptions local;
  std::string local_group_by = "role,regularizer,beta";
  auto* c_local =
      app.add_subcommand("local", "run a sweep on this machine: coordinator and workers as children");
  c_local->add_option("sweep", local.file, "sweep YAML file")->required();
  c_local->add_option("--workers", local.workers, "worker processes (default 1)")->check(CLI::Range(1, 256));
  c_local
      ->add_option("--slots", local.slots,
                   "concurrent jobs per worker (default: cores / workers, at least 1)")
      ->check(CLI::Range(1, 256));
  c_local->add_option("--db", local.db, "SQLite file (kept: rerunning reuses finished jobs)");
  auto* local_group_by_option = c_local->add_option(
      "--group-by", local_group_by,
      "how to aggregate the printed results ('' for none; by default also by info_in_return and "
      "base_policy when the sweep varies them)");
  c_local->add_option("--report", local.report_dir, "also write the report (figures, summary) here");
  c_local->add_option("--format", local.format, "table, csv or json")
      ->check(CLI::IsMember({"table", "csv", "json"}));

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  auto split = [](const std::string& s) {
    std::vector<std::string> v;
    for (auto p : Split(s, ",", true)) v.emplace_back(StripWhitespace(p));
    return v;
  };
  if (c_fields->parsed()) return PrintFields(fields_format, std::cout);
  if (c_local->parsed()) {
    local.group_by = split(local_group_by);
    local.group_by_given = local_group_by_option->count() > 0;
    return Local(local);
  }
  auto creds = MakeChannelCredentials(co.tls);
  if (!creds.ok()) {
    std::cerr << "tells: " << creds.status().message() << "\n";
    return 2;
  }
  Connection c(co, *std::move(creds));
  if (c_submit->parsed()) return Submit(c, submit);
  if (c_list->parsed()) return List(c);
  if (c_status->parsed()) return Status(c, sweep);
  if (c_watch->parsed()) return Watch(c, sweep);
  if (c_cancel->parsed()) return Cancel(c, sweep);
  if (c_results->parsed()) return Results(c, sweep, split(group_by), format);
  if (c_curves->parsed()) return PrintCurves(c, job, doc_format);
  if (c_policy->parsed()) return PrintPolicy(c, job, doc_format);
  if (c_workers->parsed()) return Workers(c, all_workers, workers_limit);
  if (c_report->parsed()) return Report(c, report_sweeps, report_dir);
  if (c_export->parsed()) return Export(c, out);
  return 2;
}
