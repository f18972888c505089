// `tells fields`: the job schema (common/job/fields.h) as a table, or as the Markdown page
// docs/job-fields.md (which CI checks is current).
#pragma once

#include <ostream>
#include <string>

namespace tells {

// format: "table" or "markdown". Returns the exit code.
int PrintFields(const std::string& format, std::ostream& out);

}  // namespace tells
