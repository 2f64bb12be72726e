#include "smodp/models/text_encoder.h"

#include <cctype>
#include <cmath>
#include <cstdint>

#include "smodp/models/diffusion.h"

namespace smodp::models {
namespace {

uint64_t fnv1a(const std::string& s) {
  uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : s) {
    h ^= c;
    h *= 0x100000001b3ULL;
  }
  return h;
}

void add_feature(const std::string& feature, float weight, std::vector<double>& acc) {
  std::vector<float> v(acc.size());
  initial_noise(fnv1a(feature), v.data(), static_cast<int>(v.size()));
  for (size_t i = 0; i < acc.size(); ++i) acc[i] += weight * v[i];
}

}  // namespace

std::vector<float> lexical_embedding(const std::string& text, int dim) {
  std::vector<double> acc(static_cast<size_t>(dim), 0.0);
  std::string word;
  auto flush = [&]() {
    if (word.empty()) return;
    add_feature("w:" + word, 1.0f, acc);
    const std::string padded = "#" + word + "#";
    for (size_t i = 0; i + 3 <= padded.size(); ++i)
      add_feature("t:" + padded.substr(i, 3), 0.5f, acc);
    word.clear();
  };
  for (unsigned char c : text) {
    if (std::isalnum(c))
      word.push_back(static_cast<char>(std::tolower(c)));
    else
      flush();
  }
  flush();
  double n = 0.0;
  for (double x : acc) n += x * x;
  n = std::sqrt(n);
  std::vector<float> out(static_cast<size_t>(dim), 0.0f);
  if (n > 0.0)
    for (int i = 0; i < dim; ++i) out[i] = static_cast<float>(acc[i] / n);
  return out;
}

}  // namespace smodp::models
