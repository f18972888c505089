// `tells local`: a whole stack on one machine (local.cc).
#pragma once

#include <string>
#include <vector>

namespace tells {

struct LocalOptions {
  std::string file;
  int workers = 1;
  int slots = 0;  // concurrent jobs per worker; 0: the cores shared out among the workers
  std::string db = "tells-local.db";
  std::vector<std::string> group_by = {"role", "regularizer", "beta"};
  bool group_by_given = false;  // else also by the config fields the sweep varies (WithVaryingConfig)
  std::string format = "table";
  std::string report_dir;  // also write the report here, if set
  std::string dashboard;   // also serve the dashboard on this HOST:PORT for the run, if set
};
int Local(const LocalOptions& o);

}  // namespace tells
