// The SIMD path switch (include/cobotsafe/simd.hpp): the path that runs is the one COBOTSAFE_SIMD asks for when
// the CPU has it, never one the CPU lacks; make test runs the kernel's vector tests once on each path.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "cobotsafe/cobotsafe.hpp"

namespace {

using cobotsafe::SimdPath;
using cobotsafe::SimdRequest;

TEST(Simd, RunsTheRequestedPathOrSaysWhyNot) {
    const SimdPath best = cobotsafe::best_simd_path(), running = cobotsafe::simd_path();
    const char* asked = std::getenv("COBOTSAFE_SIMD");
    std::printf("  SIMD path: %s (best on this CPU: %s; COBOTSAFE_SIMD=%s)\n", cobotsafe::simd_path_name(running),
                cobotsafe::simd_path_name(best), asked ? asked : "(unset)");
    EXPECT_LE(static_cast<int>(running), static_cast<int>(best)) << "never a path the CPU lacks";
    switch (cobotsafe::simd_request()) {
        case SimdRequest::automatic: EXPECT_EQ(running, best); break;
        case SimdRequest::granted: EXPECT_STREQ(cobotsafe::simd_path_name(running), asked); break;
        case SimdRequest::unsupported:
            EXPECT_EQ(running, best);
            std::printf("  the CPU lacks the path asked for (%s): %s runs\n", asked, cobotsafe::simd_path_name(best));
            break;
        case SimdRequest::unknown: EXPECT_EQ(running, SimdPath::portable); break;
    }
}

}  // namespace
