// The node's input checks and output bounds, without DDS traffic (node_test.cc has that).
#include "smodp/dds/checks.h"

#include <gtest/gtest.h>

#include <cmath>
#include <thread>

namespace smodp::dds {
namespace {

TEST(BoundedText, ShortTextIsKeptAndLongTextIsCutAtACharacterBoundary) {
  EXPECT_EQ(bounded_text("open the drawer"), "open the drawer");
  const std::string long_text(1000, 'a');
  EXPECT_EQ(bounded_text(long_text).size(), kMaxTextBytes);
  EXPECT_EQ(bounded_text(long_text).substr(kMaxTextBytes - 3), "...");
  // "é" is two bytes: a cut inside one backs off to its first byte.
  std::string accents;
  for (int i = 0; i < 20; ++i) accents += "\xc3\xa9";
  const std::string cut = bounded_text(accents, 12);  // 9 bytes of text fit, 4 whole characters
  EXPECT_EQ(cut, "\xc3\xa9\xc3\xa9\xc3\xa9\xc3\xa9...");
  EXPECT_EQ(bounded_text("a\x1b[2Jb\n"), "a?[2Jb?");  // no terminal control from input
}

TEST(CheckJointState, CountsNamesAndFiniteValues) {
  float out[3];
  const double pos[3] = {0.1, 0.2, 0.3};
  EXPECT_EQ(check_joint_state(nullptr, 0, pos, 3, {}, 3, out), "");
  EXPECT_FLOAT_EQ(out[2], 0.3f);
  EXPECT_NE(check_joint_state(nullptr, 0, pos, 2, {}, 3, out).find("2 values"), std::string::npos);
  const double bad[3] = {0.1, NAN, 0.3};
  EXPECT_NE(check_joint_state(nullptr, 0, bad, 3, {}, 3, out).find("position[1] is not finite"),
            std::string::npos);
  const double huge[3] = {0.1, 1e300, 0.3};  // finite, but an infinity as a float
  EXPECT_NE(check_joint_state(nullptr, 0, huge, 3, {}, 3, out).find("out of float range"),
            std::string::npos);
  const char* names[3] = {"c", nullptr, "a"};
  EXPECT_EQ(check_joint_state(names, 3, pos, 3, {"a", "c"}, 2, out), "");
  EXPECT_FLOAT_EQ(out[0], 0.3f);  // "a" is the third joint
  EXPECT_FLOAT_EQ(out[1], 0.1f);
  EXPECT_NE(check_joint_state(names, 3, pos, 3, {"b", "c"}, 2, out).find("no joint named 'b'"),
            std::string::npos);
  EXPECT_NE(check_joint_state(names, 2, pos, 3, {"a", "c"}, 2, out).find("lengths differ"),
            std::string::npos);
  EXPECT_NE(check_joint_state(nullptr, 0, nullptr, 3, {}, 3, out), "");
}

TEST(DescribeUnknownTask, QuotesABoundedPieceAndTheSize) {
  const std::string why = describe_unknown_task(std::string(100 * 1024, 'z'), 8);
  EXPECT_LT(why.size(), kMaxQuotedBytes + 80);
  EXPECT_NE(why.find("102400 bytes"), std::string::npos) << why;
  EXPECT_NE(why.find("8 tasks"), std::string::npos) << why;
}

TEST(LogLimiter, OneLinePerIntervalPerReasonAndCountsTheRest) {
  LogLimiter lim(std::chrono::milliseconds(50));
  uint64_t left_out = 99;
  EXPECT_TRUE(lim.allow("a", &left_out));
  EXPECT_EQ(left_out, 0u);
  for (int i = 0; i < 1000; ++i) EXPECT_FALSE(lim.allow("a", &left_out));
  EXPECT_TRUE(lim.allow("b", &left_out));  // reasons are limited separately
  std::this_thread::sleep_for(std::chrono::milliseconds(60));
  EXPECT_TRUE(lim.allow("a", &left_out));
  EXPECT_EQ(left_out, 1000u);
}

TEST(PublishSchedule, PeriodicWithAtMostOneEarlyPublicationPerPeriod) {
  PublishSchedule s(100);
  EXPECT_TRUE(s.due(0, false));
  EXPECT_FALSE(s.due(10, false));
  EXPECT_TRUE(s.due(20, true));   // a change, the period's one early publication
  EXPECT_FALSE(s.due(30, true));  // another change waits for the period
  EXPECT_TRUE(s.due(100, false));
  int published = 0;
  for (int64_t t = 101; t < 10100; ++t) published += s.due(t, true);  // a change every tick
  EXPECT_LE(published, 2 * 100);
}

}  // namespace
}  // namespace smodp::dds
