# bench/: the application: config, profiles, sessions, metrics, CLI.
add_library(axisbench_bench
  src/config.cpp
  src/profile.cpp
  src/session_row.cpp
  src/session_csv.cpp
  src/session_files.cpp
  src/metrics.cpp
  src/controller_design.cpp
  src/simulation.cpp
  src/cli.cpp)
target_include_directories(axisbench_bench PUBLIC include)
target_compile_definitions(axisbench_bench PRIVATE AXISBENCH_VERSION="${AXISBENCH_VERSION_STRING}")
target_link_libraries(axisbench_bench
  PUBLIC axisbench_control axisbench_devices axisbench_emulator axisbench_rigbus
         axisbench_transport nlohmann_json::nlohmann_json
         fmt::fmt
  PRIVATE tomlplusplus::tomlplusplus CLI11::CLI11 spdlog::spdlog axisbench_warnings)

add_executable(axisbench src/main.cpp)
target_link_libraries(axisbench PRIVATE axisbench_bench axisbench_warnings)
