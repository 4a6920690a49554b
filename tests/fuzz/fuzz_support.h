// What the fuzz targets share (docs/fuzzing.md): a check that stops the run on a broken
// invariant, the chunked input of the targets that take a sequence of messages, and a file in
// memory for the readers that only open paths. Header-only and free of GoogleTest, so that the
// same targets build with libFuzzer (clang, FLS_FUZZ) and with the corpus replay driver.
#pragma once

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <span>
#include <string>
#include <vector>

// Aborts with the condition and `what` when `cond` is false: libFuzzer then saves the input as
// a crash. Always on, whatever NDEBUG says.
#define FLS_FUZZ_CHECK(cond, what)                                                         \
  do {                                                                                     \
    if (!(cond)) {                                                                         \
      std::fprintf(stderr, "%s:%d: invariant broken: %s: %s\n", __FILE__, __LINE__, #cond, \
                   std::string(what).c_str());                                             \
      std::abort();                                                                        \
    }                                                                                      \
  } while (0)

namespace fls::fuzz {

// Splits `data` into chunks, each a u16 little-endian length followed by that many bytes; a
// last chunk shorter than its length takes what remains (so every input means something).
// The seed generator writes the same layout (AppendChunk).
inline std::vector<std::span<const uint8_t>> SplitChunks(std::span<const uint8_t> data) {
  std::vector<std::span<const uint8_t>> chunks;
  while (data.size() >= 2) {
    const size_t length = std::min<size_t>(data[0] | data[1] << 8, data.size() - 2);
    chunks.push_back(data.subspan(2, length));
    data = data.subspan(2 + length);
  }
  return chunks;
}

inline void AppendChunk(std::vector<uint8_t>* out, std::span<const uint8_t> chunk) {
  const size_t length = std::min<size_t>(chunk.size(), 0xffff);
  out->push_back(static_cast<uint8_t>(length & 0xff));
  out->push_back(static_cast<uint8_t>(length >> 8));
  out->insert(out->end(), chunk.begin(), chunk.begin() + static_cast<std::ptrdiff_t>(length));
}

// `bytes` as a file in memory (memfd) that the file readers open by path; closed with this
// object. Not copyable.
class MemoryFile {
 public:
  explicit MemoryFile(std::span<const uint8_t> bytes) : fd_(memfd_create("fls-fuzz", 0)) {
    FLS_FUZZ_CHECK(fd_ >= 0, "memfd_create failed");
    size_t written = 0;
    while (written < bytes.size()) {
      const ssize_t n = write(fd_, bytes.data() + written, bytes.size() - written);
      FLS_FUZZ_CHECK(n > 0, "write to the memfd failed");
      written += static_cast<size_t>(n);
    }
  }
  ~MemoryFile() { close(fd_); }
  MemoryFile(const MemoryFile&) = delete;
  MemoryFile& operator=(const MemoryFile&) = delete;

  std::string path() const { return "/proc/self/fd/" + std::to_string(fd_); }

 private:
  int fd_;
};

}  // namespace fls::fuzz
