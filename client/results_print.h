// Printing result rows (client/results.h) as `tells results` and `tells local` do: a
// table, CSV or JSON, per job or per group.
#pragma once

#include <ostream>
#include <string>
#include <vector>

#include "client/results.h"

namespace tells {

// Per job: job, role, regularizer, beta, every field the sweep varied, seed, alice_job,
// state, then the metrics (the table shows the main ones, CSV and JSON all). JSON gives
// numbers and booleans as such.
void PrintRows(const std::vector<JobResult>& rows, const std::string& format, std::ostream& out);
// Per group: the fields grouped by, n, and each metric's mean and std.
void PrintGroups(const std::vector<GroupRow>& groups, const std::vector<std::string>& by,
                 const std::string& format, std::ostream& out);
// PrintRows without group_by, else PrintGroups of the groups.
void PrintResults(const std::vector<JobResult>& rows, const std::vector<std::string>& group_by,
                  const std::string& format, std::ostream& out);
// False (and a message on stderr naming it and the known ones) for an unknown field.
bool CheckGroupBy(const std::vector<std::string>& group_by);

}  // namespace tells
