#include "fls/common/envelope.h"

#include <gtest/gtest.h>

#include "fls/testing/test_support.h"

namespace fls {
namespace {

TEST(Envelope, RoundTripsACommand) {
  wire::Command c;
  c.set_id(12);
  c.mutable_set_range()->set_range_m(40);
  const auto bytes = MakeEnvelope(kVesselId, 3, 99, wire::KIND_COMMAND, 12.5, c);
  auto env = ParseEnvelope(bytes);
  ASSERT_OK(env);
  EXPECT_EQ(env->version(), kWireVersion);
  EXPECT_EQ(env->destination_id(), 3u);
  EXPECT_EQ(env->message_id(), 99u);
  EXPECT_DOUBLE_EQ(env->timestamp_s(), 12.5);
  wire::Command back;
  ASSERT_OK(ParsePayload(*env, &back));
  EXPECT_EQ(back.set_range().range_m(), 40);
}

TEST(Envelope, RefusesAnotherVersion) {
  wire::Envelope e;
  e.set_version(2);
  e.set_kind(wire::KIND_COMMAND);
  const std::string s = e.SerializeAsString();
  auto r = ParseEnvelope(std::span(reinterpret_cast<const uint8_t*>(s.data()), s.size()));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("version 2"), std::string::npos);
}

TEST(Envelope, RefusesUnknownKindAndGarbage) {
  wire::Envelope e;
  e.set_version(kWireVersion);
  e.set_kind(static_cast<wire::MessageKind>(77));
  const std::string s = e.SerializeAsString();
  EXPECT_FALSE(ParseEnvelope(std::span(reinterpret_cast<const uint8_t*>(s.data()), s.size())).ok());
  const std::vector<uint8_t> junk = {0xFF, 0xFF, 0xFF, 0xFF, 0x0F};
  EXPECT_FALSE(ParseEnvelope(junk).ok());
  EXPECT_FALSE(ParseEnvelope({}).ok());  // Empty: version 0.
}

TEST(Envelope, PayloadOfTheWrongTypeIsAnError) {
  wire::Envelope e;
  e.set_version(kWireVersion);
  e.set_kind(wire::KIND_COMMAND);
  e.set_payload(std::string("\xFF\xFF\xFF", 3));
  wire::Command c;
  const Status s = ParsePayload(e, &c);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("command"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace fls
