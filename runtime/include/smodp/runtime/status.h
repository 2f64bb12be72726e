// Error reporting of the runtime: codes plus a fixed-size message, no exceptions, no heap.
#pragma once

#include <cstdarg>
#include <cstdio>

namespace smodp::runtime {

enum class ErrorCode : int {
  kOk = 0,
  kInvalidArgument = 1,   // a null pointer, a bad size, an option out of range
  kCorruptModel = 2,      // the file is not a valid .smodp (structure, bounds, shapes)
  kChecksumMismatch = 3,  // a data segment or the whole file fails its CRC
  kUnsupportedModel = 4,  // valid file this runtime cannot run (format or planner version)
  kArenaTooSmall = 5,
  kBadObservation = 6,  // wrong image size or count, NaN/Inf proprio
  kUnknownTask = 7,
  kInternal = 8,
  kIo = 9,  // a file cannot be opened, read or mapped
};

const char* to_string(ErrorCode c);

struct Status {
  ErrorCode code = ErrorCode::kOk;
  char message[256] = {0};

  bool ok() const { return code == ErrorCode::kOk; }
  static Status Ok() { return Status(); }
  static Status Error(ErrorCode c, const char* fmt, ...) __attribute__((format(printf, 2, 3))) {
    Status s;
    s.code = c;
    va_list ap;
    va_start(ap, fmt);
    std::vsnprintf(s.message, sizeof(s.message), fmt, ap);
    va_end(ap);
    return s;
  }
};

}  // namespace smodp::runtime
