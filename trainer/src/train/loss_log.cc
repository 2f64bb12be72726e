#include "loss_log.h"

#include <cinttypes>
#include <sstream>
#include <stdexcept>

#include "smodp/models/atomic_file.h"
#include "smodp/models/safetensors.h"

namespace smodp::trainer {
namespace {

constexpr const char* kHeader = "step,total,diff,lb,inter,intra,lr,seconds";

const char* format_row(const LossRow& r, char* buf, size_t n) {
  // %.9g round-trips a float and keeps doubles comparable across a resumed run.
  std::snprintf(buf, n, "%" PRId64 ",%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.3f\n", r.step, r.terms.total,
                r.terms.diff, r.terms.lb, r.terms.inter, r.terms.intra, r.lr, r.seconds);
  return buf;
}

void write_row(std::FILE* f, const LossRow& r) {
  char buf[256];
  std::fputs(format_row(r, buf, sizeof buf), f);
}

}  // namespace

std::vector<LossRow> parse_loss_csv(const std::string& text) {
  std::vector<LossRow> rows;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line.rfind("step", 0) == 0) continue;
    LossRow r;
    long long step = 0;
    // A row cut short by a kill does not parse completely and is dropped.
    if (std::sscanf(line.c_str(), "%lld,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &step, &r.terms.total,
                    &r.terms.diff, &r.terms.lb, &r.terms.inter, &r.terms.intra, &r.lr,
                    &r.seconds) == 8) {
      r.step = step;
      rows.push_back(r);
    }
  }
  return rows;
}

LossLog::LossLog(const std::string& path, bool resume, int64_t keep_until) : path_(path) {
  if (resume) {
    std::vector<uint8_t> bytes;
    try {
      bytes = models::read_file(path);
    } catch (const std::exception&) {
    }
    for (const auto& r : parse_loss_csv(std::string(bytes.begin(), bytes.end())))
      if (r.step <= keep_until) rows_.push_back(r);
  }
  // The rows kept are rewritten as a whole file before appending: truncating the log in place
  // and a kill before the rewrite finished would lose the rows of every earlier segment of the
  // run, which the resumed run cannot recompute (docs/reliability.md, "Faults").
  std::string text = std::string(kHeader) + "\n";
  char row[256];
  for (const auto& r : rows_) text += format_row(r, row, sizeof row);
  models::write_file_atomic(path, text);
  f_ = std::fopen(path.c_str(), "a");
  if (!f_) throw std::runtime_error("cannot write " + path);
}

LossLog::~LossLog() {
  if (f_) std::fclose(f_);
}

void LossLog::append(const LossRow& r) {
  write_row(f_, r);
  std::fflush(f_);
  rows_.push_back(r);
}

}  // namespace smodp::trainer
