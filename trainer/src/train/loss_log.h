// losses.csv and loss_curve.png of a training run (internal to the trainer).
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "smodp/trainer/model.h"

namespace smodp::trainer {

struct LossRow {
  int64_t step = 0;  // updates done after this one (1-based)
  LossTerms terms;
  double lr = 0, seconds = 0;
};

// Appends rows to DIR/losses.csv, flushing each, so a killed run keeps what it logged.
class LossLog {
 public:
  // Fresh: truncates the file. Resuming: keeps the rows with step <= keep_until (those a
  // killed run logged after its last checkpoint are dropped, as the resumed run redoes them).
  LossLog(const std::string& path, bool resume, int64_t keep_until);
  ~LossLog();
  LossLog(const LossLog&) = delete;
  LossLog& operator=(const LossLog&) = delete;
  void append(const LossRow& r);
  const std::vector<LossRow>& rows() const { return rows_; }

 private:
  std::string path_;
  std::FILE* f_ = nullptr;
  std::vector<LossRow> rows_;
};

std::vector<LossRow> parse_loss_csv(const std::string& text);

// Draws the loss terms against the step on a log scale, with axes and a legend. Returns
// false (writing nothing) when the build has no OpenCV.
bool plot_losses(const std::vector<LossRow>& rows, const std::string& png_path);

}  // namespace smodp::trainer
