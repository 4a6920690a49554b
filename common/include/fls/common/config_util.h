// Protobuf text-format configs: load with errors that name the file, line and column; print
// with every default filled in so `--print-config` shows what the daemon really runs with.
#pragma once

#include <google/protobuf/message.h>

#include <cstdint>
#include <string>

#include "fls/common/limits.h"
#include "fls/common/status.h"

namespace fls {

// Parses text-format `text` into `*message` (cleared first). `source` names it in errors.
Status ParseTextConfig(const std::string& text, const std::string& source,
                       google::protobuf::Message* message);

// The text of the config or command file at `path`: a regular file (a directory, a device such
// as /dev/zero or a pipe is refused) of at most `max_bytes`. Errors name the file and why.
Result<std::string> ReadConfigText(const std::string& path,
                                   uint64_t max_bytes = limits::kMaxTextFileBytes);

// Reads (as ReadConfigText) and parses the file at `path`.
Status LoadTextConfig(const std::string& path, google::protobuf::Message* message);

// Where the config file at `path` sets the field a validation error is about: `message` starts
// with the field's dotted name (as "partials.jpeg_quality must be 1..100" does). Returns
// " (PATH line N sets NAME)", or "" when the file does not set it (a default or a flag's value)
// or cannot be read. For the one line a daemon prints when its config is refused.
std::string WhereConfigSets(const std::string& path, const google::protobuf::Message& prototype,
                            const std::string& message);

// Sets every unset optional field of `*message` (recursively) to its default, so that the
// text form shows every setting.
void FillDefaults(google::protobuf::Message* message);

// The text form of `message` with defaults filled in.
std::string ConfigToText(const google::protobuf::Message& message);

}  // namespace fls
