#include "fls/topside/console_access.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <filesystem>
#include <fstream>

#include "fls/testing/test_support.h"

namespace fls::topside {
namespace {

constexpr const char* kSecret = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";
const std::string kBearer = std::string("Bearer ") + kSecret;

ConsoleEndpoint Loopback() { return {"127.0.0.1", 8080, true}; }
ConsoleEndpoint Lan() { return {"192.168.1.20", 8080, false}; }

ConsoleRequest Get(std::string_view target, std::string_view host = "127.0.0.1:8080") {
  ConsoleRequest r;
  r.method = "GET";
  r.target = target;
  r.host = host;
  r.authorization = kBearer;
  return r;
}

TEST(ConsoleGate, AnswersOnlyToItsOwnAddressAndOnLoopbackToTheLocalhostNames) {
  EXPECT_EQ(ConsoleGate::AllowedHosts(Loopback()),
            (std::vector<std::string>{"127.0.0.1:8080", "localhost:8080", "[::1]:8080"}));
  EXPECT_EQ(ConsoleGate::AllowedHosts(Lan()), std::vector<std::string>{"192.168.1.20:8080"});
  EXPECT_EQ(ConsoleGate::AllowedHosts({"::1", 80, true}),
            (std::vector<std::string>{"[::1]:80", "[::1]", "localhost:80", "localhost",
                                      "127.0.0.1:80", "127.0.0.1"}));
  const ConsoleGate gate(kSecret, 8080);
  EXPECT_TRUE(gate.Check(Get("/api/state", "192.168.1.20:8080"), Lan()).allowed());
  // On the ship's network "localhost" is not this machine for the one who asks.
  EXPECT_EQ(gate.Check(Get("/api/state", "localhost:8080"), Lan()).status, 421);
  EXPECT_EQ(gate.Check(Get("/api/state", "attacker.example:8080"), Lan()).status, 421);
  EXPECT_EQ(gate.Check(Get("/api/state", "192.168.1.20"), Lan()).status, 421);
}

TEST(ConsoleGate, TakesTheSecretAsABearerTokenOrItsCookieOnly) {
  const ConsoleGate gate(kSecret, 8080);
  EXPECT_EQ(gate.cookie_name(), "fls_console_8080");
  ConsoleRequest r = Get("/");
  EXPECT_TRUE(gate.Check(r, Loopback()).allowed());
  const std::string spaced = std::string("bearer  ") + kSecret + " ";
  r.authorization = spaced;
  EXPECT_TRUE(gate.Check(r, Loopback()).allowed());
  const std::string basic = std::string("Basic ") + kSecret;
  r.authorization = basic;
  EXPECT_EQ(gate.Check(r, Loopback()).status, 401);
  r.authorization = "";
  EXPECT_EQ(gate.Check(r, Loopback()).status, 401);
  const std::string cookie = std::string("a=b; fls_console_8080=") + kSecret;
  r.cookie = cookie;
  EXPECT_TRUE(gate.Check(r, Loopback()).allowed());
  const std::string prefix = std::string("fls_console_8080=") + kSecret + "0";
  r.cookie = prefix;
  EXPECT_EQ(gate.Check(r, Loopback()).status, 401);
  const std::string other = std::string("fls_console_808=") + kSecret;
  r.cookie = other;
  EXPECT_EQ(gate.Check(r, Loopback()).status, 401);
}

TEST(ConsoleGate, ChecksTheHostBeforeTheSecretAndTheOriginBeforeTheLogin) {
  const ConsoleGate gate(kSecret, 8080);
  ConsoleRequest r = Get("/login?token=wrong", "attacker.example");
  EXPECT_EQ(gate.Check(r, Loopback()).status, 421);
  r.host = "127.0.0.1:8080";
  r.origin = "http://attacker.example";
  EXPECT_EQ(gate.Check(r, Loopback()).status, 403);
  r.origin = "http://localhost:8080";
  EXPECT_EQ(gate.Check(r, Loopback()).status, 401);
  const std::string good = std::string("/login?token=") + kSecret;
  r.target = good;
  const ConsoleVerdict v = gate.Check(r, Loopback());
  EXPECT_EQ(v.status, 303);
  EXPECT_EQ(v.location, "/");
  EXPECT_EQ(v.set_cookie,
            std::string("fls_console_8080=") + kSecret + "; Path=/; HttpOnly; SameSite=Strict");
}

TEST(ConsoleGate, RefusesAPostThatIsNotJsonAndAnUpgradeWithoutAProperKey) {
  const ConsoleGate gate(kSecret, 8080);
  ConsoleRequest post = Get("/api/commands");
  post.method = "POST";
  post.content_type = "text/plain;charset=UTF-8";
  EXPECT_EQ(gate.Check(post, Loopback()).status, 415);
  post.content_type = " application/json ; charset=utf-8";
  EXPECT_TRUE(gate.Check(post, Loopback()).allowed());
  ConsoleRequest ws = Get("/ws");
  ws.websocket_upgrade = true;
  EXPECT_EQ(gate.Check(ws, Loopback()).status, 400);
  for (std::string_view key :
       {"", "dGhlIHNhbXBsZSBub25jZQ=", "dGhlIHNhbXBsZSBub25jZQ=A", "dGhlIHNhbXBsZSBub2 jZQ=="}) {
    ws.websocket_key = key;
    EXPECT_EQ(gate.Check(ws, Loopback()).status, 400) << key;
  }
  ws.websocket_key = "dGhlIHNhbXBsZSBub25jZQ==";
  EXPECT_TRUE(gate.Check(ws, Loopback()).allowed());
}

TEST(ConsoleSecret, IsMadeOnceWithMode0600AndKeptAcrossRestarts) {
  const std::string dir = test::TempDir("console_secret");
  const std::string path = dir + "/console.secret";
  auto first = LoadOrCreateConsoleSecret(path);
  ASSERT_OK(first);
  EXPECT_EQ(first->size(), kConsoleSecretHexDigits);
  struct stat st {};
  ASSERT_EQ(::stat(path.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  auto again = LoadOrCreateConsoleSecret(path);
  ASSERT_OK(again);
  EXPECT_EQ(*again, *first);
  // Deleting the file rotates it.
  std::filesystem::remove(path);
  auto rotated = LoadOrCreateConsoleSecret(path);
  ASSERT_OK(rotated);
  EXPECT_NE(*rotated, *first);
}

TEST(ConsoleSecret, AFileOthersMayReadOrThatHoldsNoSecretIsRefusedNamingIt) {
  const std::string dir = test::TempDir("console_secret_bad");
  const std::string path = dir + "/console.secret";
  ASSERT_OK(LoadOrCreateConsoleSecret(path));
  ::chmod(path.c_str(), 0644);
  auto open = LoadOrCreateConsoleSecret(path);
  ASSERT_FALSE(open.ok());
  EXPECT_NE(open.status().message().find(path), std::string::npos) << open.status().message();
  EXPECT_NE(open.status().message().find("0644"), std::string::npos) << open.status().message();
  ::chmod(path.c_str(), 0600);
  { std::ofstream(path, std::ios::trunc) << "not a secret\n"; }
  auto garbage = LoadOrCreateConsoleSecret(path);
  ASSERT_FALSE(garbage.ok());
  EXPECT_NE(garbage.status().message().find("delete it"), std::string::npos);
  std::filesystem::remove(path);
  std::filesystem::create_directory(path);
  EXPECT_FALSE(LoadOrCreateConsoleSecret(path).ok());
}

TEST(ConsoleMessages, ParseTheFourOpsAndSayWhyOfAnythingElse) {
  auto m = ParseConsoleMessage(R"({"op": "command", "request_id": 4, "vehicle": "a",
                                   "command": {"kind": "set_tilt"}})");
  EXPECT_EQ(m.op, ConsoleMessage::Op::kCommand);
  EXPECT_EQ(m.request_id, 4);
  EXPECT_EQ(m.vehicle, "a");
  EXPECT_EQ(m.command["kind"], "set_tilt");
  EXPECT_EQ(ParseConsoleMessage(R"({"op": "state"})").op, ConsoleMessage::Op::kState);
  EXPECT_EQ(ParseConsoleMessage(R"({"op": "select", "vehicle": "b"})").vehicle, "b");
  for (const char* bad : {"", "[]", R"({"op": 1})", R"({"op": "select"})",
                          R"({"op": "command", "vehicle": []})", R"({"op": "shutdown"})"}) {
    const auto b = ParseConsoleMessage(bad);
    EXPECT_EQ(b.op, ConsoleMessage::Op::kInvalid) << bad;
    EXPECT_FALSE(b.error.empty()) << bad;
  }
}

}  // namespace
}  // namespace fls::topside
