// Distributions over Alice's actions: softmax of logits and KL divergence in bits, as
// both training and exact evaluation compute them (the same operations in the same order).
#pragma once

#include "common/game/game.h"

namespace tells {

// Numerically stable softmax of n logits; writes probabilities and their logs.
void Softmax(const double* logits, int n, double* p, double* logp);

// KL[p || q] in bits over kNumActions entries.
double KlBits(const double* p, const double* q);

}  // namespace tells
