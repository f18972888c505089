// Alice's per-transition loss and its gradient (docs/model.md; the paper's Algorithms 1 and 2).
//
// The loss at one transition only involves the parameters at the transition's state
// s_t: the logits of every goal there, logits[h * kNumActions + a], and the value
// V_g(s_t). Everything else (advantage, return, coefficients) is a constant of the
// transition, computed before the update as the algorithms prescribe:
//
//   loss = -advantage * log pi_g(a_t)                                (policy gradient)
//          - beta_kl * KL[pi_g || pi_0] / ln 2                       (action information)
//          + sum_{h != g} cf_coef[h] * log pi_h(a_t)                 (state information)
//          - eta * H[pi_g]                                           (entropy, nats)
//          + value_weight * (V - target)^2                           (baseline)
// with pi_0 = sum_h rho_h pi_h (rho the goal prior, or the posterior p(h|s_t): alice.h's
// BasePolicy). For action information beta_kl = beta and cf_coef = 0;
// for state information beta_kl = 0 and cf_coef[h] = beta / ln 2 * rho_h * R_cf(t, g, h).
#pragma once

#include <span>

#include "common/game/distributions.h"
#include "common/game/game.h"

namespace tells {

struct TransitionTerms {
  int num_goals = 2;
  const double* rho = nullptr;      // pi_0's goal weights, num_goals entries: the prior, or p(g|s_t)
  int goal = 0;                     // the episode's goal g
  int action = 0;                   // a_t
  double advantage = 0.0;           // R~_t - V_g(s_t) at the start of this update, held constant
  double target = 0.0;              // R~_t, what V regresses toward
  double beta_kl = 0.0;             // weight of KL[pi_g || pi_0] in bits
  const double* cf_coef = nullptr;  // per goal, or nullptr
  double eta = 0.0;
  double value_weight = 0.5;
};

// Returns the loss. If dlogits is non-null it receives d loss / d logits (same layout as
// logits); if dvalue is non-null it receives d loss / d V.
double AliceTransitionLoss(std::span<const double> logits, double value, const TransitionTerms& t,
                           double* dlogits, double* dvalue);

}  // namespace tells
