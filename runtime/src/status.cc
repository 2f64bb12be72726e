#include "smodp/runtime/status.h"

namespace smodp::runtime {

const char* to_string(ErrorCode c) {
  switch (c) {
    case ErrorCode::kOk:
      return "ok";
    case ErrorCode::kInvalidArgument:
      return "invalid argument";
    case ErrorCode::kCorruptModel:
      return "corrupt model";
    case ErrorCode::kChecksumMismatch:
      return "checksum mismatch";
    case ErrorCode::kUnsupportedModel:
      return "unsupported model";
    case ErrorCode::kArenaTooSmall:
      return "arena too small";
    case ErrorCode::kBadObservation:
      return "bad observation";
    case ErrorCode::kUnknownTask:
      return "unknown task";
    case ErrorCode::kInternal:
      return "internal error";
    case ErrorCode::kIo:
      return "i/o error";
  }
  return "unknown error";
}

}  // namespace smodp::runtime
