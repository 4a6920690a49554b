// The vessel's commands to a vehicle as the tests of the vehicle's state make them: each one an
// Envelope's bytes as the link delivers it, around the default mission origin.
#pragma once

#include <cstdint>
#include <vector>

#include "fls/common/envelope.h"
#include "fls/common/geo.h"
#include "fls/proto/wire.pb.h"

namespace fls::test {

// The Envelope the vessel sends `c` in, to vehicle 1.
inline std::vector<uint8_t> CommandBytes(const wire::Command& c) {
  return MakeEnvelope(kVesselId, 1, c.id(), wire::KIND_COMMAND, 0.0, c);
}

// A point `x_m` east and `y_m` north of the default mission origin (43.095, 5.93).
inline geo::LatLon LatLon(double x_m, double y_m) {
  return geo::LocalFrame::Create({43.095, 5.93})->ToLatLon({x_m, y_m}).value();
}

inline wire::Command SetRange(uint64_t id, double range_m) {
  wire::Command c;
  c.set_id(id);
  c.mutable_set_range()->set_range_m(range_m);
  return c;
}

// A GO BACK to (x_m, y_m) of the mission origin, radius 2 m.
inline wire::Command GoBack(uint64_t id, double x_m, double y_m) {
  const geo::LatLon p = LatLon(x_m, y_m);
  wire::Command c;
  c.set_id(id);
  c.mutable_go_back()->set_lat_deg(p.lat_deg);
  c.mutable_go_back()->set_lon_deg(p.lon_deg);
  c.mutable_go_back()->set_radius_m(2);
  return c;
}

}  // namespace fls::test
