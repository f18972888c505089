// `tells report SWEEP --out DIR`: the paper's figures and a summary from a finished sweep.
//
//   fig1_policies.{png,svg}   Alice's policy per goal (arrows proportional to action
//                             probabilities) over KL[pi_g || pi_0] (action) or
//                             log2 p(s|g)/p(s) (state), per regulariser and beta
//   fig2_best.{png,svg}       Bob's normalized length (running mean, 500 episodes) and the
//   fig2_mean.{png,svg}       share of episodes Alice beats Bob (1,000) against Bob's steps:
//                             the best of N Bobs per Alice, and the mean over all Bobs
//   fig3_keydoor.{png,svg}    keydoor: master-key vs own-key pick-ups during Alice's
//                             training, and Bob's beats-or-ties rate per beta
//   summary.csv, summary.md   per game, regulariser, info_in_return and beta: mean ± std
//                             over Alices; the paper's claims, each reproduced or not
// Figures are drawn by gnuplot (pngcairo and svg terminals).
#pragma once

#include <string>
#include <vector>

#include "client/connection.h"

namespace tells {

// One report over one or more sweeps (e.g. the two sweeps of deploy/sweeps/paper.yaml).
int Report(Connection& c, const std::vector<std::string>& sweeps, const std::string& out_dir);

}  // namespace tells
