// Small file helpers that never leave a half-written file behind.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <vector>

#include "fls/common/status.h"

namespace fls {

// OK if a file can be written at `path` (it is not a directory, its directory exists and is
// writable), so an output named by a flag is refused at start rather than at exit. The
// message names the path and what is wrong.
Status CheckOutputFile(const std::string& path);

// Writes `bytes` to `path` through a temporary file and a rename, so readers see the old
// file or the new one, never a partial one.
Status WriteFileAtomic(const std::string& path, std::span<const uint8_t> bytes);
Status WriteFileAtomic(const std::string& path, const std::string& text);
// As WriteFileAtomic, and durable: the temporary file is fdatasync'ed before the rename and the
// directory synced after, so that after a power loss `path` holds the old bytes or the new ones.
// IoError naming the file and what failed; the temporary file is then removed.
Status WriteFileDurable(const std::string& path, std::span<const uint8_t> bytes);
// Syncs the directory holding `path`, so that a file just created or renamed there keeps its
// name after a power loss. Best effort: a directory that cannot be opened is left as it is.
void SyncParentDirectory(const std::string& path);

// `json` pretty-printed, atomically.
Status WriteJsonFile(const std::string& path, const nlohmann::json& json);

// The whole file, or an error naming it.
Result<std::vector<uint8_t>> ReadFileBytes(const std::string& path);
// The whole file as text, or an error naming it (NotFound if it cannot be opened).
Result<std::string> ReadTextFile(const std::string& path);
// The file parsed as JSON: NotFound if it cannot be opened, Corruption (naming it) if it is not
// JSON.
Result<nlohmann::json> ReadJsonFile(const std::string& path);

// Creates `dir` and its parents if missing; an error names the directory.
Status EnsureDirectory(const std::string& dir);

// The directory of the running executable (from /proc/self/exe), or "." if it cannot be read:
// where the tools find the daemons built beside them.
std::string ExecutableDir();

}  // namespace fls
