#include <array>
#include <cstdint>

#include <gtest/gtest.h>

#include "axisbench/can/frame.hpp"

namespace axisbench::can {
namespace {

TEST(CanFrame, MakeCopiesBytesAndLength) {
  const std::array<std::uint8_t, 3> bytes{1, 2, 3};
  const CanFrame f = CanFrame::make(0x1F00A3C1, bytes, true, 42);
  EXPECT_EQ(f.id, 0x1F00A3C1U);
  EXPECT_TRUE(f.extended);
  EXPECT_EQ(f.dlc, 3);
  EXPECT_EQ(f.timestamp_us, 42U);
  ASSERT_EQ(f.payload().size(), 3U);
  EXPECT_EQ(f.payload()[2], 3);
  EXPECT_EQ(f.data[3], 0);
  EXPECT_TRUE(f.valid());
}

TEST(CanFrame, MakeClampsToEightBytes) {
  const std::array<std::uint8_t, 10> bytes{};
  EXPECT_EQ(CanFrame::make(1, bytes).dlc, 8);
}

TEST(CanFrame, ValidChecksIdWidth) {
  CanFrame f;
  f.extended = false;
  f.id = 0x7FF;
  EXPECT_TRUE(f.valid());
  f.id = 0x800;
  EXPECT_FALSE(f.valid());
  f.extended = true;
  EXPECT_TRUE(f.valid());
  f.id = 0x20000000;
  EXPECT_FALSE(f.valid());
  f.id = 1;
  f.dlc = 9;
  EXPECT_FALSE(f.valid());
}

TEST(CanFrame, EqualityIgnoresBytesBeyondDlc) {
  CanFrame a = CanFrame::make(5, std::array<std::uint8_t, 2>{9, 8});
  CanFrame b = a;
  b.data[5] = 0xAA;  // not part of the frame
  EXPECT_EQ(a, b);
  b.data[1] = 7;
  EXPECT_NE(a, b);
  b = a;
  b.timestamp_us = 1;
  EXPECT_NE(a, b);
  EXPECT_TRUE(same_content(a, b));
}

}  // namespace
}  // namespace axisbench::can
