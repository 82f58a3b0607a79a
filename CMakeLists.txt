cmake_minimum_required(VERSION 3.18)

# The version lives in include/cobotsafe/version.hpp only.
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/include/cobotsafe/version.hpp" _version_line
     REGEX "^#define COBOTSAFE_VERSION ")
string(REGEX REPLACE ".*\"([0-9.]+)\".*" "\\1" COBOTSAFE_VERSION "${_version_line}")
project(cobotsafe VERSION ${COBOTSAFE_VERSION} LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(COBOTSAFE_BUILD_TESTS "Build the GoogleTest suite" OFF)
option(COBOTSAFE_BUILD_BENCHMARKS "Build the C++ benchmark" OFF)
option(COBOTSAFE_BUILD_EXAMPLES "Build the C++ example" OFF)
option(COBOTSAFE_BUILD_PYTHON "Build the nanobind extension" OFF)
option(COBOTSAFE_NATIVE "Optimise for this machine's CPU (-march=native); not portable" OFF)

add_library(cobotsafe
  src/core/batch.cpp
  src/core/cloud_sort.cpp
  src/core/kernel.cpp
  src/core/impact.cpp
  src/core/pool.cpp
  src/core/prune.cpp
  src/core/records.cpp
  src/core/segment.cpp
  src/core/simd.cpp
  src/core/solve.cpp
  src/core/validate.cpp
  src/core/workspace.cpp)
add_library(cobotsafe::cobotsafe ALIAS cobotsafe)
target_include_directories(cobotsafe PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_compile_features(cobotsafe PUBLIC cxx_std_17)
# The Workspace's worker threads (src/core/pool.cpp).
find_package(Threads REQUIRED)
target_link_libraries(cobotsafe PUBLIC Threads::Threads)
set_target_properties(cobotsafe PROPERTIES POSITION_INDEPENDENT_CODE ON)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  # No errno and no FP traps let GCC vectorise sqrt and selects; IEEE results are unchanged (no fast-math).
  # No contracted multiply-adds: every build and every runtime clone (src/core/clones.hpp) rounds alike.
  target_compile_options(cobotsafe PRIVATE -Wall -Wextra -Wpedantic -fno-math-errno -fno-trapping-math -ffp-contract=off)
  if(COBOTSAFE_NATIVE)
    target_compile_options(cobotsafe PRIVATE -march=native)
  endif()
endif()

if(COBOTSAFE_BUILD_PYTHON)
  find_package(Python 3.9 COMPONENTS Interpreter Development.Module REQUIRED)
  find_package(nanobind CONFIG REQUIRED)
  # NOMINSIZE: nanobind compiles a module with -Os by default, and the bindings instantiate the cloud loader
  # (cobotsafe/cloud.hpp, a template) in it: at -Os its loop took 7 ns a point against 2.2 at -O3 (3x the
  # monitor's conversion time, docs/benchmarks.md "Monitor latency").
  nanobind_add_module(_core NOMINSIZE NB_STATIC bindings/core.cpp)
  target_link_libraries(_core PRIVATE cobotsafe)
  install(TARGETS _core LIBRARY DESTINATION cobotsafe)
endif()

if(COBOTSAFE_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  # Reads the shared test vectors (tests/data/kernel.json); Debian's nlohmann-json3-dev, see the Makefile.
  find_package(nlohmann_json 3 REQUIRED)
  add_executable(cobotsafe_tests
    tests/cpp/test_kernel.cpp
    tests/cpp/test_vectors.cpp
    tests/cpp/test_validation.cpp
    tests/cpp/test_allocation.cpp
    tests/cpp/test_cloud.cpp
    tests/cpp/test_cloud_view.cpp
    tests/cpp/test_budget.cpp
    tests/cpp/test_mass_bound.cpp
    tests/cpp/test_ratio_ends.cpp
    tests/cpp/test_cloud_sort.cpp
    tests/cpp/test_psd_fast.cpp
    tests/cpp/test_zone_boundary.cpp
    tests/cpp/test_impact.cpp
    tests/cpp/test_threads.cpp
    tests/cpp/test_pool.cpp
    tests/cpp/test_simd.cpp)
  # Only the public headers: the tests must not lean on the kernel's internals (src/core) ...
  target_include_directories(cobotsafe_tests PRIVATE tests/cpp)
  # ... except the unit tests of the reflected-mass bounds, of the batched ratio solve and of the validation's
  # fast PSD path, of the spatial sort's keys and of the thread pool, building blocks tested on their own.
  set_source_files_properties(tests/cpp/test_mass_bound.cpp tests/cpp/test_ratio_ends.cpp tests/cpp/test_psd_fast.cpp
    tests/cpp/test_cloud_sort.cpp tests/cpp/test_pool.cpp PROPERTIES
    INCLUDE_DIRECTORIES "${CMAKE_CURRENT_SOURCE_DIR}/src/core")
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(cobotsafe_tests PRIVATE -Wall -Wextra)
  endif()
  target_link_libraries(cobotsafe_tests PRIVATE cobotsafe GTest::gtest GTest::gtest_main
    nlohmann_json::nlohmann_json)
  target_compile_definitions(cobotsafe_tests PRIVATE
    COBOTSAFE_TESTVECTORS="${CMAKE_CURRENT_SOURCE_DIR}/tests/data/kernel.json")
  include(GoogleTest)
  gtest_discover_tests(cobotsafe_tests)
endif()

if(COBOTSAFE_BUILD_BENCHMARKS)
  add_executable(cobotsafe_bench benchmarks/bench_kernel.cpp)
  target_link_libraries(cobotsafe_bench PRIVATE cobotsafe)
  # The flags the kernel library was compiled with, printed beside every timing.
  string(TOUPPER "${CMAKE_BUILD_TYPE}" _bt)
  set(_flags "${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${_bt}} -fno-math-errno -fno-trapping-math -ffp-contract=off")
  if(COBOTSAFE_NATIVE)
    string(APPEND _flags " -march=native")
  endif()
  target_compile_definitions(cobotsafe_bench PRIVATE COBOTSAFE_BENCH_FLAGS="${_flags}")
  if(COBOTSAFE_NATIVE)
    target_compile_options(cobotsafe_bench PRIVATE -march=native)
  endif()
endif()

if(COBOTSAFE_BUILD_EXAMPLES)
  add_executable(cobotsafe_example examples/minimal.cpp)
  target_link_libraries(cobotsafe_example PRIVATE cobotsafe)
endif()

# Install headers, library and a CMake package so that find_package(cobotsafe) works.
if(NOT SKBUILD)
  include(GNUInstallDirs)
  include(CMakePackageConfigHelpers)
  install(TARGETS cobotsafe EXPORT cobotsafeTargets
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  # include/cobotsafe holds the public headers only: the kernel's own types (setup.hpp, buffers.hpp) stay in src/core.
  install(DIRECTORY include/cobotsafe DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} FILES_MATCHING PATTERN "*.hpp")
  install(EXPORT cobotsafeTargets NAMESPACE cobotsafe:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/cobotsafe)
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/cobotsafeConfigVersion.cmake
    COMPATIBILITY SameMinorVersion)
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/cobotsafeConfig.cmake
    "include(CMakeFindDependencyMacro)\nfind_dependency(Threads)\n"
    "include(\"\${CMAKE_CURRENT_LIST_DIR}/cobotsafeTargets.cmake\")\n")
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/cobotsafeConfig.cmake
    ${CMAKE_CURRENT_BINARY_DIR}/cobotsafeConfigVersion.cmake
    DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/cobotsafe)
endif()
