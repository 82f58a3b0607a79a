# Builds examples/minimal.cpp against an installed cobotsafe, the way an integrator's project would:
#   cmake -S examples/consumer -B build/consumer -DCMAKE_PREFIX_PATH=<install prefix>
cmake_minimum_required(VERSION 3.18)
project(cobotsafe_consumer LANGUAGES CXX)
find_package(cobotsafe 0.1 REQUIRED)
add_executable(consumer ../minimal.cpp)
target_link_libraries(consumer PRIVATE cobotsafe::cobotsafe)
