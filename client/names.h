// How the CLI names the protocol's enums: the words users see in tables, JSON and CSV.
#pragma once

#include <string_view>

#include "tells/v1/tells.pb.h"

namespace tells {

std::string_view Name(v1::Role r);         // alice, bob
std::string_view Name(v1::JobState s);     // blocked, pending, running (leased), done, failed, cancelled
std::string_view Name(v1::SweepState s);   // running, cancelling, done, failed, cancelled
std::string_view Name(v1::WorkerState s);  // alive, lost, gone, forgotten

}  // namespace tells
