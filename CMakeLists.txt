cmake_minimum_required(VERSION 3.22)
project(axisbench VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# ccache when installed (scripts/setup.sh installs it): a rebuild of the same sources, from this
# checkout or another one (the base directory makes paths relative; the build directory is left
# out of the hash, so debug info may name the first checkout that compiled a file), takes minutes
# less. A machine without it compiles every file each time.
find_program(AXISBENCH_CCACHE ccache)
if(AXISBENCH_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${CMAKE_SOURCE_DIR}
      CCACHE_NOHASHDIR=1 ${AXISBENCH_CCACHE})
endif()

# LLVM's lld when the compiler can use it (setup.sh installs it): it links a test program in
# about 40 % of GNU ld's time, and CI links some 40 programs in each of its four builds.
option(AXISBENCH_LLD "Link with lld when the compiler takes -fuse-ld=lld" ON)
if(AXISBENCH_LLD)
  include(CheckLinkerFlag)
  check_linker_flag(CXX "-fuse-ld=lld" AXISBENCH_HAVE_LLD)
  if(AXISBENCH_HAVE_LLD)
    add_link_options(-fuse-ld=lld)
  endif()
endif()

option(AXISBENCH_WERROR "Treat warnings as errors" ON)
option(AXISBENCH_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(AXISBENCH_BENCHMARKS "Build the Google Benchmark programs" ON)

# Warnings for our own targets only (third-party headers are SYSTEM includes).
add_library(axisbench_warnings INTERFACE)
target_compile_options(axisbench_warnings INTERFACE -Wall -Wextra -Wconversion -Wshadow -Wpedantic)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  # GCC 12 reports -Wrestrict false positives inside std::string operator+ (GCC PR 105651).
  target_compile_options(axisbench_warnings INTERFACE -Wno-restrict)
endif()
if(AXISBENCH_WERROR)
  target_compile_options(axisbench_warnings INTERFACE -Werror)
endif()
if(AXISBENCH_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  # GCC's flow analysis under -fsanitize=address reports -Wmaybe-uninitialized false positives
  # inside Boost.Beast's parser (boost::optional in basic_parser::content_length); the release
  # build keeps the warning as an error, so only the instrumented build drops it.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_options(axisbench_warnings INTERFACE -Wno-maybe-uninitialized)
  endif()
endif()

# The software version recorded in every session.json.
execute_process(COMMAND git describe --always --dirty --tags
  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR} OUTPUT_VARIABLE AXISBENCH_GIT_DESCRIBE
  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT AXISBENCH_GIT_DESCRIBE)
  set(AXISBENCH_GIT_DESCRIBE "unknown")
endif()
set(AXISBENCH_VERSION_STRING "${PROJECT_VERSION}+${AXISBENCH_GIT_DESCRIBE}")

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Boost 1.74 REQUIRED)
find_package(Threads REQUIRED)

add_subdirectory(control)
add_subdirectory(drivers)
add_subdirectory(plant_emulator)
add_subdirectory(bench)

include(CTest)
if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(AXISBENCH_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(benchmarks)
endif()
