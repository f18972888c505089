// Deterministic elementary functions for the training code.
//
// glibc picks its exp/log/expf/... implementation at run time by CPU feature (an FMA
// variant on CPUs that have FMA), and the variants may differ in the last bit. Training
// results must be bit-identical for the same binary on any x86-64 machine, so the
// training library uses these instead: the same additions, multiplications and
// divisions in the same order everywhere (compiled with -ffp-contract=off), accurate to
// a few units in the last place over the ranges training uses.
#pragma once

#include <bit>
#include <cstdint>
#include <limits>

namespace tells::dmath {

inline constexpr double kLn2Hi = 6.93147180369123816490e-01;  // ln 2, upper bits (e * kLn2Hi exact)
inline constexpr double kLn2Lo = 1.90821492927058770002e-10;  // ln 2 - kLn2Hi
inline constexpr double kInvLn2 = 1.44269504088896338700e+00;

// 2^(j/32), j = 0..31, correctly rounded.
inline constexpr double kExp2Table[32] = {
    0x1.0000000000000p+0, 0x1.059b0d3158574p+0, 0x1.0b5586cf9890fp+0, 0x1.11301d0125b51p+0,
    0x1.172b83c7d517bp+0, 0x1.1d4873168b9aap+0, 0x1.2387a6e756238p+0, 0x1.29e9df51fdee1p+0,
    0x1.306fe0a31b715p+0, 0x1.371a7373aa9cbp+0, 0x1.3dea64c123422p+0, 0x1.44e086061892dp+0,
    0x1.4bfdad5362a27p+0, 0x1.5342b569d4f82p+0, 0x1.5ab07dd485429p+0, 0x1.6247eb03a5585p+0,
    0x1.6a09e667f3bcdp+0, 0x1.71f75e8ec5f74p+0, 0x1.7a11473eb0187p+0, 0x1.82589994cce13p+0,
    0x1.8ace5422aa0dbp+0, 0x1.93737b0cdc5e5p+0, 0x1.9c49182a3f090p+0, 0x1.a5503b23e255dp+0,
    0x1.ae89f995ad3adp+0, 0x1.b7f76f2fb5e47p+0, 0x1.c199bdd85529cp+0, 0x1.cb720dcef9069p+0,
    0x1.d5818dcfba487p+0, 0x1.dfc97337b9b5fp+0, 0x1.ea4afa2a490dap+0, 0x1.f50765b6e4540p+0};
inline constexpr double kLn2Over32Hi = 0x1.62e42fee00000p-6;  // 32 significant bits: n * hi is exact
inline constexpr double kLn2Over32Lo = 0x1.a39ef35793c76p-38;
inline constexpr double k32OverLn2 = 0x1.71547652b82fep+5;

// e^x. Returns +inf above ~709.78 and 0 below ~-745.
inline double Exp(double x) {
  // x = (32 k + j) ln2/32 + r, |r| <= ln2/64: e^x = 2^k 2^(j/32) e^r. Adding 1.5 * 2^52
  // rounds x * 32/ln2 to the nearest integer n (ties to even) and leaves n in the low bits.
  constexpr double kShifter = 0x1.8p52;
  const double ts = x * k32OverLn2 + kShifter;
  const double nd = ts - kShifter;
  const int64_t n = std::bit_cast<int64_t>(ts) - std::bit_cast<int64_t>(kShifter);
  const double r = (x - nd * kLn2Over32Hi) - nd * kLn2Over32Lo;
  // Taylor to r^6 (remainder below 2e-17), Estrin's scheme for a short dependency chain.
  const double r2 = r * r;
  const double p = (1.0 + r) + r2 * ((0.5 + r * (1.0 / 6.0)) +
                                     r2 * ((1.0 / 24.0 + r * (1.0 / 120.0)) + r2 * (1.0 / 720.0)));
  const double scaled = kExp2Table[n & 31] * p;
  const int64_t k = n >> 5;  // floor(n / 32)
  if (x > -708.0 && x < 708.0) {
    // Normal result: add k to the exponent field.
    return std::bit_cast<double>(std::bit_cast<int64_t>(scaled) + (k << 52));
  }
  if (!(x == x)) return x;  // NaN
  if (x > 709.782712893384) return std::numeric_limits<double>::infinity();
  if (x < -745.1332191019411) return 0.0;
  // Near the ends of the range: scale by 2^k in two steps so subnormal results are right.
  const int64_t k1 = k / 2;
  const int64_t k2 = k - k1;
  const double s1 = std::bit_cast<double>(static_cast<uint64_t>(k1 + 1023) << 52);
  const double s2 = std::bit_cast<double>(static_cast<uint64_t>(k2 + 1023) << 52);
  return scaled * s1 * s2;
}

// For m in [1 + j/64, 1 + (j+1)/64): invc ~ 1/c_j with 27 significant bits (so that
// invc times the top 26 bits of m is exact) and -log(invc) as hi + lo.
struct LogEntry {
  double invc, logc_hi, logc_lo;
};
inline constexpr LogEntry kLogTable[64] = {
    {0x1.fc07f00000000p-1, 0x1.fe02b6b106791p-8, -0x1.e44b538c673f4p-67},
    {0x1.f4465a0000000p-1, 0x1.7b91acfd5b11cp-6, 0x1.893fa9f13608bp-61},
    {0x1.ecc07b4000000p-1, 0x1.39e87a97ebd60p-5, -0x1.2eea4e14b9eebp-61},
    {0x1.e573ac8000000p-1, 0x1.b42dd821971bfp-5, 0x1.59a2992e6c2f1p-62},
    {0x1.de5d6e4000000p-1, 0x1.16536ee637ae1p-4, -0x1.795a3e8c22e2fp-60},
    {0x1.d77b654000000p-1, 0x1.51b074546183fp-4, 0x1.f2be39a2ee43ap-58},
    {0x1.d0cb590000000p-1, 0x1.8c345d1319b21p-4, 0x1.165a151e21805p-63},
    {0x1.ca4b304000000p-1, 0x1.c5e549b9bc743p-4, 0x1.83785fc7988c2p-58},
    {0x1.c3f8f00000000p-1, 0x1.fec9141dbeabbp-4, 0x1.51728cfa743d2p-59},
    {0x1.bdd2b88000000p-1, 0x1.1b72adc6f67a0p-3, 0x1.765811ab86d64p-57},
    {0x1.b7d6c3c000000p-1, 0x1.371fc28be8f75p-3, -0x1.e739a4dd29430p-57},
    {0x1.b203640000000p-1, 0x1.526e5e5a1b438p-3, -0x1.646ff8a44628fp-57},
    {0x1.ac5701c000000p-1, 0x1.6d60fe139d21dp-3, -0x1.409e26930694ep-57},
    {0x1.a6d01a8000000p-1, 0x1.87fa05f60c911p-3, -0x1.3b3fdbfdfec45p-57},
    {0x1.a16d3f8000000p-1, 0x1.a23bc2722b563p-3, 0x1.371c46c9dad0ep-57},
    {0x1.9c2d150000000p-1, 0x1.bc2866ead8cd6p-3, 0x1.20e73a20c1255p-57},
    {0x1.970e4f8000000p-1, 0x1.d5c216b8fbb91p-3, 0x1.6e843597e4e95p-57},
    {0x1.920fb48000000p-1, 0x1.ef0add51c5937p-3, -0x1.615c869ea6c9ep-57},
    {0x1.8d3018c000000p-1, 0x1.0402597c4d041p-2, -0x1.25b842eb0d405p-58},
    {0x1.886e5f0000000p-1, 0x1.1058bfb6e4ad5p-2, 0x1.ebfa0ab694872p-58},
    {0x1.83c977c000000p-1, 0x1.1c898bdf999fbp-2, 0x1.3688e7467969ap-58},
    {0x1.7f405fc000000p-1, 0x1.2895a168e86a3p-2, 0x1.b49a4c158e5a4p-56},
    {0x1.7ad2208000000p-1, 0x1.347dd9cf87d55p-2, -0x1.e7298afcac144p-58},
    {0x1.767dce4000000p-1, 0x1.404308716a7e4p-2, -0x1.0947b608291adp-56},
    {0x1.7242880000000p-1, 0x1.4be5f937778a1p-2, -0x1.cb366b633ad24p-58},
    {0x1.6e1f76c000000p-1, 0x1.5767715355a6cp-2, 0x1.7472db277b34cp-56},
    {0x1.6a13cd0000000p-1, 0x1.62c82f679c795p-2, 0x1.2e3d7c8efd073p-56},
    {0x1.661ec6c000000p-1, 0x1.6e08ea55ba1e4p-2, -0x1.1669b3a5ed67ap-56},
    {0x1.623fa78000000p-1, 0x1.792a55cfd47a3p-2, -0x1.cd8896e21107fp-56},
    {0x1.5e75bb8000000p-1, 0x1.842d1dc7e8b17p-2, 0x1.520c5198a2321p-56},
    {0x1.5ac056c000000p-1, 0x1.8f11e844662c8p-2, -0x1.c29a58ac76a48p-56},
    {0x1.571ed3c000000p-1, 0x1.99d958207e08bp-2, -0x1.94a6889da0bf2p-57},
    {0x1.5390948000000p-1, 0x1.a484093c5bb0ap-2, 0x1.e42535bc6b91fp-57},
    {0x1.5015014000000p-1, 0x1.af1293557786bp-2, 0x1.1fac22557863fp-57},
    {0x1.4cab888000000p-1, 0x1.b985893f310fbp-2, 0x1.9d5ec53ca1dc4p-56},
    {0x1.49539e4000000p-1, 0x1.c3dd7a6ddad4dp-2, 0x1.d5d7052dd8d5bp-56},
    {0x1.460cbc8000000p-1, 0x1.ce1af0b65f3ebp-2, 0x1.ee14af2ab41bdp-56},
    {0x1.42d6624000000p-1, 0x1.d83e72b5a2f3fp-2, -0x1.b0729163f052fp-56},
    {0x1.3fb0140000000p-1, 0x1.e2488197c6c26p-2, 0x1.ebd8f458ff4f1p-58},
    {0x1.3c995a4000000p-1, 0x1.ec399d3d68cc0p-2, 0x1.c3eee5407abecp-58},
    {0x1.3991c2c000000p-1, 0x1.f6123fac028acp-2, 0x1.85ddb0f2dbdacp-56},
    {0x1.3698df4000000p-1, 0x1.ffd2e07e7f498p-2, 0x1.57e740d93051ap-56},
    {0x1.33ae45c000000p-1, 0x1.04bdf9c9126d2p-1, 0x1.ab170401bcf6ap-55},
    {0x1.30d1900000000p-1, 0x1.0986f51573521p-1, -0x1.b7012b52b08adp-56},
    {0x1.2e025c0000000p-1, 0x1.0e4498651cc8cp-1, -0x1.02a3442cd7e2ep-58},
    {0x1.2b404ac000000p-1, 0x1.12f71974befbcp-1, 0x1.7b488c68d0880p-55},
    {0x1.288b014000000p-1, 0x1.179eab95099a1p-1, -0x1.34c78c8dcc029p-56},
    {0x1.25e2270000000p-1, 0x1.1c3b820513c25p-1, -0x1.016c1c4c47e3ep-55},
    {0x1.2345678000000p-1, 0x1.20cdcd2a2ab6ep-1, -0x1.a0af0bc1c2a69p-55},
    {0x1.20b470c000000p-1, 0x1.2555bcf50f7cbp-1, 0x1.f0a9d6d6c77d2p-56},
    {0x1.1e2ef3c000000p-1, 0x1.29d37fd6ab08bp-1, -0x1.835149a46fb18p-56},
    {0x1.1bb4a40000000p-1, 0x1.2e47437640268p-1, 0x1.0550861a53315p-55},
    {0x1.1945380000000p-1, 0x1.32b133a121d71p-1, 0x1.b02ab5b483c16p-56},
    {0x1.16e0688000000p-1, 0x1.37117b79747b6p-1, -0x1.25f7edb59a859p-56},
    {0x1.1485f10000000p-1, 0x1.3b684465ffc23p-1, -0x1.be1214272a1eep-57},
    {0x1.12358e8000000p-1, 0x1.3fb5b83a16f42p-1, 0x1.83ca7540e3c9ap-55},
    {0x1.0fef010000000p-1, 0x1.43f9fe4d9ce68p-1, -0x1.ddf6119049c7ap-55},
    {0x1.0db20a8000000p-1, 0x1.48353d2fa88dfp-1, 0x1.e167a2ed26d9fp-55},
    {0x1.0b7e6ec000000p-1, 0x1.4c679b014ee3ap-1, -0x1.39184c8b37fe1p-55},
    {0x1.0953f38000000p-1, 0x1.50913cdf1686bp-1, 0x1.6b3ce96e9a006p-55},
    {0x1.073260c000000p-1, 0x1.54b2464419498p-1, -0x1.518debbecdad3p-56},
    {0x1.05197f8000000p-1, 0x1.58cadb57d7989p-1, 0x1.87b792ec93103p-56},
    {0x1.03091b4000000p-1, 0x1.5cdb1dea41765p-1, -0x1.7d6070e4ffcfep-55},
    {0x1.0101010000000p-1, 0x1.60e32f46788d9p-1, -0x1.ab9bb52fa5345p-56},
};

// log x for x near 1 (|x - 1| < 1/16): 2 atanh((x-1)/(x+1)) by its odd series.
inline double LogNearOne(double x) {
  const double f = x - 1.0;
  const double s = f / (2.0 + f);
  const double z = s * s;
  const double z2 = z * z;
  const double z4 = z2 * z2;
  // p = 1/3 + z/5 + ... + z^7/17; |s| < 1/31 leaves a remainder below 1e-26.
  const double p = ((1.0 / 3.0 + z * (1.0 / 5.0)) + z2 * (1.0 / 7.0 + z * (1.0 / 9.0))) +
                   z4 * ((1.0 / 11.0 + z * (1.0 / 13.0)) + z2 * (1.0 / 15.0 + z * (1.0 / 17.0)));
  return 2.0 * s + 2.0 * s * (z * p);
}

// Natural logarithm. Log(0) = -inf; negative or NaN inputs give NaN.
inline double Log(double x) {
  if (x > 0.9375 && x < 1.0625) return LogNearOne(x);
  uint64_t bits = std::bit_cast<uint64_t>(x);
  int64_t e = 0;
  if (!(bits - 0x0010000000000000ULL < 0x7fe0000000000000ULL)) {  // not positive normal
    if (!(x > 0.0))
      return x == 0.0 ? -std::numeric_limits<double>::infinity() : std::numeric_limits<double>::quiet_NaN();
    if (x == std::numeric_limits<double>::infinity()) return x;
    x *= 0x1p54;  // subnormal: normalise first
    bits = std::bit_cast<uint64_t>(x);
    e = -54;
  }
  e += static_cast<int64_t>(bits >> 52) - 1023;
  const uint64_t mant = bits & 0x000fffffffffffffULL;
  const LogEntry& t = kLogTable[mant >> 46];
  // m = hi + lo with hi the top 26 bits; hi * invc is exact and close to 1.
  const double m = std::bit_cast<double>(mant | 0x3ff0000000000000ULL);
  const double hi = std::bit_cast<double>((mant & ~((uint64_t{1} << 27) - 1)) | 0x3ff0000000000000ULL);
  const double lo = m - hi;
  const double r = (hi * t.invc - 1.0) + lo * t.invc;  // |r| < 1/64
  // log1p(r) = r - r^2/2 + ... - r^8/8 (remainder below 2e-17 relative to r).
  const double r2 = r * r;
  const double r4 = r2 * r2;
  const double q = ((-0.5 + r * (1.0 / 3.0)) + r2 * (-0.25 + r * (1.0 / 5.0))) +
                   r4 * ((-1.0 / 6.0 + r * (1.0 / 7.0)) + r2 * (-1.0 / 8.0));
  const double ed = static_cast<double>(e);
  return ((ed * kLn2Hi + t.logc_hi) + r) + (r2 * q + (ed * kLn2Lo + t.logc_lo));
}

inline double Pow(double base, double exponent) { return Exp(exponent * Log(base)); }

inline double Tanh(double x) {
  const double ax = x < 0 ? -x : x;
  double t;
  if (ax < 1e-3) {
    const double x2 = ax * ax;
    t = ax - ax * x2 / 3.0 + 2.0 * ax * x2 * x2 / 15.0;
  } else if (ax > 22.0) {
    t = 1.0;
  } else {
    const double e = Exp(-2.0 * ax);
    t = (1.0 - e) / (1.0 + e);
  }
  return x < 0 ? -t : t;
}

inline double Sigmoid(double x) { return 1.0 / (1.0 + Exp(-x)); }

}  // namespace tells::dmath
