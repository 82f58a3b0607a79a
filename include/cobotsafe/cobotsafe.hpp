// cobotsafe: the largest safe speed scaling under combined SSM + PFL (ISO/TS 15066).
#pragma once

#include "cobotsafe/cloud.hpp"
#include "cobotsafe/scale.hpp"
#include "cobotsafe/simd.hpp"
#include "cobotsafe/types.hpp"
#include "cobotsafe/version.hpp"
#include "cobotsafe/workspace.hpp"
