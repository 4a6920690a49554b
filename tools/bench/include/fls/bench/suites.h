// fls-bench suites. Each returns its figures as JSON (the contract's keys) and prints a table
// for people; times are medians of repeated runs, with a floor or baseline measured in the
// same run so the figures compare across machines.
#pragma once

#include <nlohmann/json.hpp>

#include "fls/common/status.h"

namespace fls::bench {

struct SimBenchOptions {
  int frames = 200;  // Per repetition.
  int repetitions = 5;
  int beams = 512;
  int samples = 1024;
};

// The simulator's ping rendering rate (one core), against the floor of writing the same
// number of bytes with a fast random generator.
Result<nlohmann::json> RunSimBench(const SimBenchOptions& options);

}  // namespace fls::bench
