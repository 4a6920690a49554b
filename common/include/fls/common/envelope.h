// Building and checking the wire Envelope (proto/fls/proto/wire.proto). Parsing is a pure
// function over bytes; every failure names what was wrong.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "fls/common/status.h"
#include "fls/proto/wire.pb.h"

namespace fls {

inline constexpr uint32_t kWireVersion = 1;
inline constexpr uint32_t kVesselId = 0;

// Serialises `payload` into an Envelope of `kind` and returns the Envelope's bytes.
std::vector<uint8_t> MakeEnvelope(uint32_t source_id, uint32_t destination_id, uint64_t message_id,
                                  wire::MessageKind kind, double timestamp_s,
                                  const google::protobuf::MessageLite& payload);

// Parses and checks an Envelope: version, a known kind, a finite timestamp.
Result<wire::Envelope> ParseEnvelope(std::span<const uint8_t> bytes);

// Parses the payload of `envelope` as `*message` (whose type must match its kind).
Status ParsePayload(const wire::Envelope& envelope, google::protobuf::MessageLite* message);

// "partial_mosaic", "vehicle_status", ... for logs.
std::string KindName(wire::MessageKind kind);

}  // namespace fls
