// The one source of truth for the version; CMake and pyproject.toml read it from here.
#pragma once

#define COBOTSAFE_VERSION "0.1.0"

namespace cobotsafe {
constexpr const char* version = COBOTSAFE_VERSION;
}  // namespace cobotsafe
