// Damaged files: truncated at many lengths and with bytes flipped all over. Every one must
// be rejected with an error (the whole-file CRC covers every byte), and none may crash, also
// with checksums off (run under AddressSanitizer by scripts/test.sh).
#include <gtest/gtest.h>

#include <cstring>

#include "smodp/runtime/model.h"
#include "test_model.h"

namespace smodp {
namespace {

using runtime::ErrorCode;

runtime::Status load(const uint8_t* p, size_t n, bool verify) {
  runtime::ModelView v;
  runtime::LoadOptions o;
  o.verify_checksums = verify;
  return runtime::load_model(p, n, &v, o);
}

std::vector<uint8_t> tiny_file() {
  testing::TestModelOptions o;
  o.int8_all_linear = true;  // both dtypes and padded rows in one file
  return testing::build_test_model(testing::tiny_config(), o);
}

// int4 experts with padding channels and padding inputs (expert_hidden 40), format version 3.
std::vector<uint8_t> tiny_int4_file() {
  testing::TestModelOptions o;
  o.int4_experts = true;
  auto cfg = testing::tiny_config();
  cfg.expert_hidden = 40;
  return testing::build_test_model(cfg, o);
}

class Corruption : public ::testing::TestWithParam<bool> {
 protected:
  std::vector<uint8_t> file() const { return GetParam() ? tiny_int4_file() : tiny_file(); }
};

TEST_P(Corruption, EveryTruncationIsRejected) {
  const auto file = this->file();
  ASSERT_TRUE(load(file.data(), file.size(), true).ok());
  std::vector<size_t> lengths;
  for (size_t n = 0; n < 4096 && n < file.size(); ++n) lengths.push_back(n);
  for (size_t n = 4096; n < file.size(); n += 997) lengths.push_back(n);
  lengths.push_back(file.size() - 1);
  for (size_t n : lengths) {
    // A fresh allocation of exactly n bytes, so reading past it is an ASAN error.
    std::vector<uint8_t> cut(file.begin(), file.begin() + static_cast<long>(n));
    const uint8_t* p = n ? cut.data() : file.data();
    const auto s = load(p, n, true);
    ASSERT_FALSE(s.ok()) << "truncated to " << n << " bytes was accepted";
    EXPECT_NE(s.message[0], '\0');
    // Without checksums a cut through the trailing alignment padding is invisible: only the
    // whole-file CRC can tell. Structure is still checked, so this must not crash.
    load(p, n, false);
    uint64_t arena;
    runtime::peek_arena_bytes(p, n, &arena);  // may succeed on a long prefix; must not crash
  }
}

TEST_P(Corruption, EveryFlippedByteIsRejected) {
  auto file = this->file();
  std::vector<size_t> positions;
  for (size_t i = 0; i < 1024; ++i) positions.push_back(i);
  for (size_t i = 1024; i < file.size(); i += 509) positions.push_back(i);
  positions.push_back(file.size() - 1);
  int checksum = 0, corrupt = 0, other = 0;
  for (size_t pos : positions) {
    // Several masks on the header, where a flip can also change structure, one elsewhere.
    const std::vector<uint8_t> masks =
        pos < 256 ? std::vector<uint8_t>{0x01, 0x80, 0xff} : std::vector<uint8_t>{0x04};
    for (uint8_t mask : masks) {
      file[pos] ^= mask;
      const auto s = load(file.data(), file.size(), true);
      ASSERT_FALSE(s.ok()) << "byte " << pos << " ^ " << int(mask) << " was accepted";
      if (s.code == ErrorCode::kChecksumMismatch)
        ++checksum;
      else if (s.code == ErrorCode::kCorruptModel)
        ++corrupt;
      else if (s.code != ErrorCode::kUnsupportedModel)
        ++other;  // e.g. format_version
      // Without checksums some flips are undetectable (a weight changes); none may crash.
      load(file.data(), file.size(), false);
      uint64_t arena;
      runtime::peek_arena_bytes(file.data(), file.size(), &arena);
      file[pos] ^= mask;
    }
  }
  EXPECT_GT(checksum, 0);
  EXPECT_GT(corrupt, 0);
  EXPECT_EQ(other, 0) << "flips reported as neither damage nor an unsupported version";
  ASSERT_TRUE(load(file.data(), file.size(), true).ok());
}

INSTANTIATE_TEST_SUITE_P(Files, Corruption, ::testing::Bool(),
                         [](const auto& info) { return info.param ? "int4" : "int8"; });

TEST(CorruptionGarbage, RandomGarbageIsRejected) {
  std::vector<uint8_t> junk(8192);
  uint64_t x = 0x9E3779B97F4A7C15ull;
  for (int round = 0; round < 200; ++round) {
    for (auto& b : junk) {
      x ^= x << 13;
      x ^= x >> 7;
      x ^= x << 17;
      b = static_cast<uint8_t>(x);
    }
    if (round % 2) std::memcpy(junk.data() + 4, "SMDP", 4);  // get past the identifier
    EXPECT_FALSE(load(junk.data(), junk.size(), true).ok());
    EXPECT_FALSE(load(junk.data(), junk.size(), false).ok());
  }
}

}  // namespace
}  // namespace smodp
