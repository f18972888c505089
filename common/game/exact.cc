#include "common/game/exact.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "common/game/det_math.h"
#include "common/game/distributions.h"

namespace tells {

ExactEval EvaluateExact(const Game& game, std::span<const double> pi, int horizon) {
  constexpr int A = kNumActions;
  const int G = game.num_goals();
  const int S = game.num_states();
  const double rho = 1.0 / G;
  ExactEval out;
  out.kl_bits.assign(static_cast<size_t>(G) * S, 0.0);
  out.action_occupancy.assign(static_cast<size_t>(G) * S, 0.0);
  out.state_occupancy.assign(static_cast<size_t>(G) * S, 0.0);

  for (int s = 0; s < S; ++s) {
    double q[A] = {0, 0, 0, 0, 0};
    for (int g = 0; g < G; ++g) {
      for (int a = 0; a < A; ++a) q[a] += rho * pi[(g * S + s) * A + a];
    }
    for (int g = 0; g < G; ++g) out.kl_bits[g * S + s] = KlBits(&pi[(g * S + s) * A], q);
  }

  const auto spawns = game.spawn_states(Role::kAlice);
  std::vector<double> d(S), next(S);
  for (int g = 0; g < G; ++g) {
    double* occ = &out.action_occupancy[g * S];
    double* vis = &out.state_occupancy[g * S];
    std::fill(d.begin(), d.end(), 0.0);
    for (int s : spawns) d[s] += 1.0 / static_cast<double>(spawns.size());
    for (int s = 0; s < S; ++s) vis[s] += d[s];
    double length = 0.0;
    for (int t = 0; t < horizon; ++t) {
      std::fill(next.begin(), next.end(), 0.0);
      double alive = 0.0;
      for (int s = 0; s < S; ++s) {
        if (d[s] == 0.0) continue;
        alive += d[s];
        occ[s] += d[s];
        for (int a = 0; a < A; ++a) {
          const double m = d[s] * pi[(g * S + s) * A + a];
          if (m == 0.0) continue;
          const Transition& tr = game.Step(Role::kAlice, s, a);
          out.reward += rho * m * game.Reward(tr, g);
          if (tr.goal == g) out.success += rho * m;
          if (tr.picked && game.holding(tr.next) == game.master_holding()) out.master_key_rate += rho * m;
          vis[tr.next] += m;
          if (tr.goal < 0) next[tr.next] += m;
        }
      }
      length += alive;
      if (alive == 0.0) break;
      d.swap(next);
    }
    out.length += rho * length;
    double vis_total = 0.0;
    for (int s = 0; s < S; ++s) vis_total += vis[s];
    for (int s = 0; s < S; ++s) {
      occ[s] /= length;
      vis[s] /= vis_total;
      out.i_action_bits += rho * occ[s] * out.kl_bits[g * S + s];
    }
  }
  for (int s = 0; s < S; ++s) {
    double marginal = 0.0;
    for (int g = 0; g < G; ++g) marginal += rho * out.state_occupancy[g * S + s];
    for (int g = 0; g < G; ++g) {
      const double qg = out.state_occupancy[g * S + s];
      if (qg > 0.0) out.i_state_bits += rho * qg * dmath::Log(qg / marginal) * dmath::kInvLn2;
    }
    // Against the posterior mixture, p(g|s) = rho_g q_g(s) / q(s) (the prior where no goal
    // visits s: no goal acts there either, so it adds nothing).
    double w[kMaxGoals];
    for (int g = 0; g < G; ++g) w[g] = marginal > 0.0 ? rho * out.state_occupancy[g * S + s] / marginal : rho;
    double mix[A] = {0, 0, 0, 0, 0};
    for (int g = 0; g < G; ++g) {
      for (int a = 0; a < A; ++a) mix[a] += w[g] * pi[(g * S + s) * A + a];
    }
    for (int g = 0; g < G; ++g) {
      const double o = out.action_occupancy[g * S + s];
      if (o > 0.0) out.i_action_bits_posterior += rho * o * KlBits(&pi[(g * S + s) * A], mix);
    }
  }
  return out;
}

}  // namespace tells
