// A small seeded generator for the simulator (placements, expert noise): splitmix64.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>

namespace smodp::sim {

class Rng {
 public:
  explicit Rng(uint64_t seed) : s_(seed) {}
  uint64_t next() {
    uint64_t z = (s_ += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }
  double unit() { return static_cast<double>(next() >> 11) * 0x1p-53; }
  float uniform(float lo, float hi) { return lo + static_cast<float>(unit()) * (hi - lo); }
  uint64_t below(uint64_t n) { return n ? next() % n : 0; }
  // A standard normal sample (Box-Muller; the second of the pair is not kept).
  double gauss() {
    const double u1 = 1.0 - unit(), u2 = unit();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2 * M_PI * u2);
  }
  uint64_t state() const { return s_; }

 private:
  uint64_t s_;
};

inline uint64_t hash_seed(const std::string& s, uint64_t a, uint64_t b) {
  uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : s) h = (h ^ c) * 0x100000001b3ULL;
  Rng r(h ^ (a * 0x9E3779B97F4A7C15ULL) ^ (b * 0xC2B2AE3D27D4EB4FULL));
  return r.next();
}

}  // namespace smodp::sim
