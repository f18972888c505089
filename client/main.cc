// tells: the command-line client of a tells coordinator.
//
// Exit codes: 0 ok, 1 the operation failed, 2 bad usage or bad input.
#include <cstdlib>
#include <functional>
#include <iostream>

#include "CLI/CLI.hpp"
#include "client/commands.h"
#include "client/dashboard/server.h"
#include "client/fields.h"
#include "client/local.h"
#include "client/report.h"
#include "common/base/process.h"
#include "common/base/strings.h"
#include "common/base/version.h"

namespace tells {
namespace {

// The flags every command that talks to a coordinator takes.
void AddConnectionFlags(CLI::App& app, ConnectionOptions& co) {
  if (const char* env = std::getenv("TELLS_COORDINATOR")) co.coordinator = env;
  if (const char* env = std::getenv("TELLS_TOKEN")) co.token = env;
  app.add_option("--coordinator", co.coordinator, "coordinator HOST:PORT (or TELLS_COORDINATOR)");
  app.add_option("--token", co.token, "bearer token (or TELLS_TOKEN)");
  app.add_option("--tls-ca", co.tls.ca, "use TLS, trusting this CA certificate (PEM)");
  app.add_option("--tls-cert", co.tls.cert, "client certificate (PEM), for a coordinator that asks for one");
  app.add_option("--tls-key", co.tls.key, "the client certificate's private key (PEM)");
  app.add_option("--timeout", co.timeout_s, "deadline of each call, in seconds")->check(CLI::Range(1, 3600));
}

// A command that talks to a coordinator: its subcommand, and what to run once parsed.
struct Command {
  CLI::App* app;
  std::function<int(Connection&)> run;
};

// Every command of a coordinator. The options they fill live in `o` (owned by the caller).
struct Options {
  SubmitOptions submit;
  std::string sweep;
  std::string format = "table";
  std::string group_by;
  int64_t job = 0;
  std::string doc_format = "json";
  bool all_workers = false;
  int workers_limit = 0;
  std::string clear_worker;
  std::vector<std::string> report_sweeps;
  std::string report_dir;
  std::string out;
  std::string listen = "127.0.0.1:8080";
};

std::vector<Command> AddCoordinatorCommands(CLI::App& app, Options& o) {
  std::vector<Command> out;
  auto* submit = app.add_subcommand("submit", "submit a sweep file");
  submit->add_option("sweep", o.submit.file, "sweep YAML file")->required();
  submit->add_option("--priority", o.submit.priority, "higher runs first")->check(CLI::Range(-1000, 1000));
  submit->add_flag("--wait", o.submit.wait, "watch until the sweep ends");
  submit
      ->add_option("--request-id", o.submit.request_id,
                   "the submit's id (default: a new one): the same id again returns the sweeps it made")
      ->check(
          [](const std::string& v) { return v.size() <= 128 ? std::string() : "at most 128 characters"; });
  out.push_back({submit, [&o](Connection& c) { return Submit(c, o.submit); }});
  out.push_back({app.add_subcommand("list", "list sweeps"), [](Connection& c) { return List(c); }});
  auto sweep_command = [&](const char* name, const char* what, int (*run)(Connection&, const std::string&)) {
    auto* cmd = app.add_subcommand(name, what);
    cmd->add_option("sweep", o.sweep, "sweep id or name")->required();
    out.push_back({cmd, [&o, run](Connection& c) { return run(c, o.sweep); }});
    return cmd;
  };
  sweep_command("status", "a sweep's counts and its unfinished jobs", Status);
  sweep_command("watch", "live progress until the sweep ends", Watch);
  sweep_command("cancel", "cancel a sweep (running jobs are stopped)", Cancel);
  auto* results = app.add_subcommand("results", "metrics of a sweep's jobs");
  results->add_option("sweep", o.sweep, "sweep id or name")->required();
  results->add_option("--group-by", o.group_by, "aggregate over seeds, e.g. role,regularizer,beta");
  results->add_option("--format", o.format, "table, csv or json")
      ->check(CLI::IsMember({"table", "csv", "json"}));
  out.push_back(
      {results, [&o](Connection& c) { return Results(c, o.sweep, SplitList(o.group_by), o.format); }});
  auto* curves = app.add_subcommand("curves", "a job's learning curves");
  curves->add_option("job", o.job, "job id")->required()->check(CLI::PositiveNumber);
  curves->add_option("--format", o.doc_format, "csv or json")->check(CLI::IsMember({"csv", "json"}));
  out.push_back({curves, [&o](Connection& c) { return PrintCurves(c, o.job, o.doc_format); }});
  auto* policy = app.add_subcommand("policy", "an Alice job's frozen policy");
  policy->add_option("job", o.job, "job id")->required()->check(CLI::PositiveNumber);
  policy->add_option("--format", o.doc_format, "json or text")->check(CLI::IsMember({"json", "text"}));
  out.push_back({policy, [&o](Connection& c) { return PrintPolicy(c, o.job, o.doc_format); }});
  auto* workers = app.add_subcommand("workers", "workers known to the coordinator");
  workers->add_flag("--all", o.all_workers, "also the workers it has forgotten (gone or lost for long)");
  workers
      ->add_option("--limit", o.workers_limit,
                   "with --all: the most recently registered forgotten workers to list (default 1000)")
      ->check(CLI::Range(1, 1000000));
  workers->add_option("--clear", o.clear_worker,
                      "let this quarantined worker be leased jobs again (admin), instead of listing");
  out.push_back({workers, [&o](Connection& c) {
                   return o.clear_worker.empty() ? Workers(c, o.all_workers, o.workers_limit)
                                                 : ClearQuarantine(c, o.clear_worker);
                 }});
  auto* report = app.add_subcommand("report", "figures and summary of a finished sweep");
  report->add_option("sweeps", o.report_sweeps, "sweep ids or names (one report over all)")->required();
  report->add_option("--out", o.report_dir, "directory for the figures and summary")->required();
  out.push_back({report, [&o](Connection& c) { return Report(c, o.report_sweeps, o.report_dir); }});
  auto* board = app.add_subcommand("dashboard", "serve the web dashboard of this coordinator");
  board->add_option("--listen", o.listen,
                    "HOST:PORT to serve on (default 127.0.0.1:8080; port 0: a free one)");
  out.push_back({board, [&o](Connection& c) { return dashboard::RunDashboard(c, o.listen); }});
  auto* exp = app.add_subcommand("export", "online backup of the coordinator's database");
  exp->add_option("--out", o.out, "SQLite file to write")->required();
  out.push_back({exp, [&o](Connection& c) { return Export(c, o.out); }});
  return out;
}

CLI::App* AddLocal(CLI::App& app, LocalOptions& local, std::string& group_by, CLI::Option** group_by_option) {
  auto* cmd = app.add_subcommand("local", "run a sweep on this machine: coordinator and workers as children");
  cmd->add_option("sweep", local.file, "sweep YAML file")->required();
  cmd->add_option("--workers", local.workers, "worker processes (default 1)")->check(CLI::Range(1, 256));
  cmd->add_option("--slots", local.slots, "concurrent jobs per worker (default: cores / workers, at least 1)")
      ->check(CLI::Range(1, 256));
  cmd->add_option("--db", local.db, "SQLite file (kept: rerunning reuses finished jobs)");
  *group_by_option = cmd->add_option("--group-by", group_by,
                                     "how to aggregate the printed results ('' for none; by default also by "
                                     "every field the sweep varies)");
  cmd->add_option("--report", local.report_dir, "also write the report (figures, summary) here");
  cmd->add_option("--format", local.format, "table, csv or json")
      ->check(CLI::IsMember({"table", "csv", "json"}));
  cmd->add_option("--dashboard", local.dashboard,
                  "also serve the dashboard while the sweep runs, on HOST:PORT (default 127.0.0.1:8080)")
      ->expected(0, 1);
  return cmd;
}

int Main(int argc, char** argv) {
  CLI::App app{"tells: submit, watch and query information-regularisation sweeps"};
  app.require_subcommand(1);
  app.set_version_flag("--version", VersionText("tells"));
  ConnectionOptions co;
  AddConnectionFlags(app, co);
  Options o;
  const std::vector<Command> commands = AddCoordinatorCommands(app, o);
  std::string fields_format = "table";
  auto* fields = app.add_subcommand("fields", "every field a job or sweep can set: type, default, range");
  fields->add_option("--format", fields_format, "table or markdown")
      ->check(CLI::IsMember({"table", "markdown"}));
  LocalOptions local;
  std::string local_group_by = "role,regularizer,beta";
  CLI::Option* local_group_by_option = nullptr;
  auto* local_cmd = AddLocal(app, local, local_group_by, &local_group_by_option);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (fields->parsed()) return PrintFields(fields_format, std::cout);
  if (local_cmd->parsed()) {
    local.group_by = SplitList(local_group_by);
    local.group_by_given = local_group_by_option->count() > 0;
    if (local_cmd->get_option("--dashboard")->count() > 0 && local.dashboard.empty())
      local.dashboard = "127.0.0.1:8080";
    return Local(local);
  }
  auto creds = MakeChannelCredentials(co.tls);
  if (!creds.ok()) {
    std::cerr << "tells: " << creds.status().message() << "\n";
    return 2;
  }
  Connection c(co, *std::move(creds));
  for (const Command& cmd : commands) {
    if (cmd.app->parsed()) return cmd.run(c);
  }
  return 2;
}

}  // namespace
}  // namespace tells

int main(int argc, char** argv) {
  tells::SetUpProcess();
  return tells::Main(argc, argv);
}
