// Include Boost.Asio through this header: Boost 1.74's asio/awaitable.hpp uses std::exchange
// without including <utility>, which GCC 12 in C++20 mode rejects.
#pragma once

// clang-format off
#include <utility>  // Must come first.
#include <boost/asio.hpp>
// clang-format on
