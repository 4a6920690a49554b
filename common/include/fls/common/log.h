// Levelled logging on stderr through spdlog: cheap when a level is off; never used inside
// per-pixel or per-ping inner loops. One line per event a person on watch would want.
#pragma once

#include <spdlog/spdlog.h>

#include <string>

namespace fls {

// Names the process in every line and sets the level ("trace".."off"); false if unknown.
bool InitLogging(const std::string& program, const std::string& level = "info");

}  // namespace fls
