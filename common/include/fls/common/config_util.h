// Protobuf text-format configs: load with errors that name the file, line and column; print
// with every default filled in so `--print-config` shows what the daemon really runs with.
#pragma once

#include <google/protobuf/message.h>

#include <string>

#include "fls/common/status.h"

namespace fls {

// Parses text-format `text` into `*message` (cleared first). `source` names it in errors.
Status ParseTextConfig(const std::string& text, const std::string& source,
                       google::protobuf::Message* message);

// Reads and parses the file at `path`.
Status LoadTextConfig(const std::string& path, google::protobuf::Message* message);

// Sets every unset optional field of `*message` (recursively) to its default, so that the
// text form shows every setting.
void FillDefaults(google::protobuf::Message* message);

// The text form of `message` with defaults filled in.
std::string ConfigToText(const google::protobuf::Message& message);

}  // namespace fls
