// The operator console's input (topside/console.h): the first byte chooses, bit 0 clear, a map
// tile request target for ParseTileTarget, or, bit 0 set, a JSON command for
// CommandFromConsole (bit 1: with a map frame, as once the vehicle has been heard); the rest of
// the input is the text. Checks: a tile key is within the zooms and the index limit and prints
// back to a target that parses to the same key; an accepted command has an action, finite
// fields in range and a box with its corners in order, and goes into an Envelope the vehicle
// can parse; a refused one says why.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "fls/common/envelope.h"
#include "fls/topside/console.h"
#include "fuzz_support.h"

namespace fls::topside {
namespace {

constexpr uint8_t kOpCommand = 0x01;
constexpr uint8_t kOpWithFrame = 0x02;
constexpr int64_t kMaxTileIndex = int64_t{1} << 32;  // console.cc's limit.

bool LatLonOk(double lat_deg, double lon_deg) {
  return std::isfinite(lat_deg) && std::isfinite(lon_deg) && std::abs(lat_deg) <= 90 &&
         std::abs(lon_deg) <= 180;
}

void CheckTile(std::string_view target) {
  const std::optional<TileKey> key = ParseTileTarget(target);
  if (!key) return;
  FLS_FUZZ_CHECK(key->z >= kMinTileZoom && key->z <= kMaxTileZoom, "zoom");
  FLS_FUZZ_CHECK(key->x >= -kMaxTileIndex && key->x <= kMaxTileIndex, "tile x");
  FLS_FUZZ_CHECK(key->y >= -kMaxTileIndex && key->y <= kMaxTileIndex, "tile y");
  const std::string printed = "/tiles/" + std::to_string(key->z) + "/" + std::to_string(key->x) +
                              "/" + std::to_string(key->y) + ".png";
  const std::optional<TileKey> again = ParseTileTarget(printed);
  FLS_FUZZ_CHECK(again && again->z == key->z && again->x == key->x && again->y == key->y,
                 "a tile key does not print back: " + printed);
}

void CheckCommand(std::string_view text, bool with_frame) {
  const nlohmann::json request = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  static const std::optional<MapFrame> kFrame = [] {
    auto f = MapFrame::Around(43.095, 5.93, 31, true);  // The simulator's default origin.
    FLS_FUZZ_CHECK(f.ok(), f.status().message());
    return std::optional<MapFrame>(*f);
  }();
  const auto command = CommandFromConsole(request, with_frame ? kFrame : std::nullopt);
  if (!command.ok()) {
    FLS_FUZZ_CHECK(!command.status().message().empty(), "refused without a reason");
    return;
  }
  const wire::Command& c = *command;
  switch (c.action_case()) {
    case wire::Command::kGoBack:
      FLS_FUZZ_CHECK(LatLonOk(c.go_back().lat_deg(), c.go_back().lon_deg()), "go_back position");
      FLS_FUZZ_CHECK(std::isfinite(c.go_back().radius_m()), "go_back radius");
      break;
    case wire::Command::kRequestDetail: {
      const auto& d = c.request_detail();
      const auto& b = d.box();
      FLS_FUZZ_CHECK(LatLonOk(b.min_lat_deg(), b.min_lon_deg()), "box corner");
      FLS_FUZZ_CHECK(LatLonOk(b.max_lat_deg(), b.max_lon_deg()), "box corner");
      FLS_FUZZ_CHECK(b.min_lat_deg() < b.max_lat_deg() && b.min_lon_deg() < b.max_lon_deg(),
                     "a box the vehicle refuses for its shape: " + request.dump());
      FLS_FUZZ_CHECK(std::isfinite(d.cell_m()) && d.cell_m() >= 0, "cell_m");
      FLS_FUZZ_CHECK(d.quality() <= 100, "quality");
      break;
    }
    case wire::Command::kSetRange:
      FLS_FUZZ_CHECK(std::isfinite(c.set_range().range_m()), "range_m");
      break;
    case wire::Command::kSetTilt:
      FLS_FUZZ_CHECK(std::isfinite(c.set_tilt().tilt_deg()), "tilt_deg");
      break;
    default:
      FLS_FUZZ_CHECK(false, "an accepted command without an action: " + request.dump());
  }
  const auto env = ParseEnvelope(MakeEnvelope(kVesselId, 1, 1, wire::KIND_COMMAND, 0.0, c));
  FLS_FUZZ_CHECK(env.ok(), "its envelope does not parse: " + env.status().message());
}

}  // namespace
}  // namespace fls::topside

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::string_view text(reinterpret_cast<const char*>(data) + 1, size - 1);
  if (data[0] & fls::topside::kOpCommand) {
    fls::topside::CheckCommand(text, (data[0] & fls::topside::kOpWithFrame) != 0);
  } else {
    fls::topside::CheckTile(text);
  }
  return 0;
}
