// The built-in deterministic lexical text encoder: a stand-in for a sentence encoder that
// needs no model weights. Labels that share words or word pieces get similar vectors.
#pragma once

#include <string>
#include <vector>

namespace smodp::models {

// Lower-cases `text`, splits it into words at non-alphanumeric characters, and sums one
// pseudo-random Gaussian vector per word (weight 1) and per character trigram of "#word#"
// (weight 0.5), each seeded by the FNV-1a hash of the feature; returns the unit vector.
// Empty text gives the zero vector.
std::vector<float> lexical_embedding(const std::string& text, int dim);

}  // namespace smodp::models
