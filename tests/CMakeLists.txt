include(GoogleTest)

# One test program per module; each registered with CTest through gtest_discover_tests.
# Optional PREFIX: prepended to the program's CTest names (so `ctest -R control` selects it).
# Optional LABELS, last: CTest labels of every test of the program. `exec` marks the programs
# that start the axisbench binary as a child process (scripts/cross-arm64.sh leaves them out
# under qemu-user, where an arm64 child cannot be exec'd without a binfmt_misc handler).
# The tests' HOME (below) exists, as a user's does: the bench never creates a missing HOME.
file(MAKE_DIRECTORY ${CMAKE_BINARY_DIR}/test-home)
# A test program's own sources compile at -O1 in every optimised build: what they test is the
# libraries, which keep the build type's flags (-O3 in Release); the assertions and fixtures
# around them compile about twice as fast at -O1 (tests/bench/test_cli_input.cpp 27 -> 11 s with
# gcc 12), and CI builds the tests in four builds. The last -O on the command line wins.
# GCC 12 at -O1 reports -Wstringop-overflow inside std::vector::insert into a vector it has just
# allocated ("writing 1 or more bytes into a region of size 0", tests/transport/
# test_can_link.cpp's Netlink::append): a false positive of its middle-end, as -Wrestrict is
# (CMakeLists.txt); the -O3 and clang builds keep the warning.
set(AXISBENCH_TEST_OPTIMIZATION "-O1" CACHE STRING
    "The test programs' own optimisation flag in optimised builds (\"\": the build type's)")
function(axisbench_test_flags name)
  if(AXISBENCH_TEST_OPTIMIZATION)
    target_compile_options(${name} PRIVATE $<$<NOT:$<CONFIG:Debug>>:${AXISBENCH_TEST_OPTIMIZATION}>)
  endif()
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    target_compile_options(${name} PRIVATE $<$<NOT:$<CONFIG:Debug>>:-Wno-stringop-overflow>)
  endif()
endfunction()
function(axisbench_test name)
  cmake_parse_arguments(PARSE_ARGV 1 arg "" "PREFIX" "LABELS")
  add_executable(${name} ${arg_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE GTest::gtest_main axisbench_warnings)
  axisbench_test_flags(${name})
  # HOME inside the build tree: what a session keeps under ~ (the allocator's table) never
  # touches the user's, nor carries from one clean build's run to the next.
  set(properties ENVIRONMENT "HOME=${CMAKE_BINARY_DIR}/test-home")
  if(arg_LABELS)
    list(APPEND properties LABELS "${arg_LABELS}")
  endif()
  if("arch" IN_LIST arg_LABELS)
    set_property(GLOBAL APPEND PROPERTY AXISBENCH_ARCH_TESTS ${name})
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_PREFIX "${arg_PREFIX}"
                       PROPERTIES ${properties})
endfunction()

axisbench_test(test_control PREFIX control. control/test_gain_design.cpp control/test_adrc_emc.cpp
  control/test_identification.cpp
  control/test_baselines.cpp control/test_loop_margins.cpp
  control/test_internal_model.cpp control/test_exact_predictor.cpp control/test_gain_search.cpp
  control/test_ladrc_reference.cpp control/test_kalman_predictor.cpp control/test_loop_noise.cpp
  LABELS arch)
target_link_libraries(test_control PRIVATE axisbench_control)
# The LADRC reference sequences (tools/ladrc_reference.py --write) and checks that they are current.
target_compile_definitions(test_control PRIVATE
  AXISBENCH_LADRC_REFERENCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/control/data")
add_test(NAME control.LadrcReference.CsvIsWhatTheReferenceWrites
  COMMAND /usr/bin/python3 ${CMAKE_SOURCE_DIR}/tools/ladrc_reference.py
          --check ${CMAKE_CURRENT_SOURCE_DIR}/control/data/ladrc_reference.csv)
add_test(NAME control.LadrcReference.LagCsvIsWhatTheReferenceWrites
  COMMAND /usr/bin/python3 ${CMAKE_SOURCE_DIR}/tools/ladrc_reference.py
          --check ${CMAKE_CURRENT_SOURCE_DIR}/control/data/ladrc_lag_reference.csv 4)

axisbench_test(test_devices devices/test_mixer.cpp devices/test_imu_link.cpp LABELS arch)
target_link_libraries(test_devices PRIVATE axisbench_devices)

axisbench_test(test_emulator emulator/test_rig_model.cpp emulator/test_fault_spec.cpp LABELS arch)
target_link_libraries(test_emulator PRIVATE axisbench_emulator)
# The firmware profiles of the emulated nodes against a test-side allocator.
axisbench_test(test_emulator_firmware emulator/test_firmware_nodes.cpp LABELS arch)
target_link_libraries(test_emulator_firmware PRIVATE axisbench_emulator axisbench_transport)

axisbench_test(test_bench bench/test_config.cpp bench/test_profile.cpp bench/test_simulation.cpp
  bench/test_console.cpp
  bench/test_recorder.cpp LABELS arch)
target_link_libraries(test_bench PRIVATE axisbench_bench)

add_subdirectory(can)
add_subdirectory(dronecan)

axisbench_test(test_transport transport/test_inprocess_bus.cpp transport/test_can_link.cpp LABELS arch)
target_link_libraries(test_transport PRIVATE axisbench_transport)

axisbench_test(test_rigbus rigbus/test_rig_nodes.cpp LABELS arch)
target_link_libraries(test_rigbus PRIVATE axisbench_emulator axisbench_rigbus)

# The bench as a full DroneCAN node against test-side fake nodes (no emulator).
# RoleMap (roles bound by unique ID follow their boards) against a directory fed by hand.
axisbench_test(test_bench_node rigbus/test_bench_node.cpp rigbus/test_role_map.cpp LABELS arch)
target_link_libraries(test_bench_node PRIVATE axisbench_rigbus axisbench_transport)

# Real SocketCAN tests: not registered with CTest (the host may have no vcan); run by
# scripts/vcan-tests.sh, directly or inside the qemu VM (scripts/vcan-vm.sh).
add_executable(test_socketcan vcan/test_socketcan.cpp)
axisbench_test_flags(test_socketcan)
target_link_libraries(test_socketcan PRIVATE axisbench_rigbus axisbench_transport GTest::gtest_main
  axisbench_warnings)

axisbench_test(test_session bench/test_session.cpp bench/test_loop_clock.cpp LABELS arch)
target_link_libraries(test_session PRIVATE axisbench_bench)
# The operator's stop: a controlled spool-down; a second stop or an abort zeroes at once.
axisbench_test(test_spool_down bench/test_spool_down.cpp)
target_link_libraries(test_spool_down PRIVATE axisbench_bench)

# The bench as a full DroneCAN node in whole sessions (an allocatee beside the static emulator).
axisbench_test(test_session_nodes bench/test_session_nodes.cpp)
target_link_libraries(test_session_nodes PRIVATE axisbench_bench)
# The session's own units on hand-made inputs: calibration and monitors.
axisbench_test(test_session_units bench/test_calibration_accumulator.cpp
  bench/test_session_monitors.cpp LABELS arch)
target_link_libraries(test_session_units PRIVATE axisbench_bench)

# It replaces the global operator new, which the sanitizer runtimes intercept themselves.
if(NOT AXISBENCH_SANITIZE)
  axisbench_test(test_no_alloc bench/test_no_alloc.cpp)
  target_link_libraries(test_no_alloc PRIVATE axisbench_bench)
endif()

axisbench_test(test_process bench/test_process.cpp LABELS exec)
target_link_libraries(test_process PRIVATE axisbench_bench)
target_compile_definitions(test_process PRIVATE AXISBENCH_BINARY="$<TARGET_FILE:axisbench>"
  AXISBENCH_SLOW_LIMITS="${CMAKE_CURRENT_SOURCE_DIR}/vcan/vm-session.toml")
add_dependencies(test_process axisbench)
axisbench_test(test_process_exits bench/test_process_exits.cpp LABELS exec)
target_link_libraries(test_process_exits PRIVATE axisbench_bench)
target_compile_definitions(test_process_exits PRIVATE AXISBENCH_BINARY="$<TARGET_FILE:axisbench>"
  PLANT_EMULATOR_BINARY="$<TARGET_FILE:plant-emulator>"
  AXISBENCH_SLOW_LIMITS="${CMAKE_CURRENT_SOURCE_DIR}/vcan/vm-session.toml")
add_dependencies(test_process_exits axisbench plant-emulator)
axisbench_test(test_threads bench/test_threads.cpp LABELS exec)
target_link_libraries(test_threads PRIVATE axisbench_bench)
target_compile_definitions(test_threads PRIVATE AXISBENCH_BINARY="$<TARGET_FILE:axisbench>"
  AXISBENCH_SLOW_LIMITS="${CMAKE_CURRENT_SOURCE_DIR}/vcan/vm-session.toml")
add_dependencies(test_threads axisbench)
# Checks the results of scripts/vcan-session-tests.sh (run by scripts/vcan-tests.sh).
add_executable(test_vcan_results vcan/test_vcan_results.cpp)
axisbench_test_flags(test_vcan_results)
target_link_libraries(test_vcan_results PRIVATE axisbench_bench GTest::gtest_main axisbench_warnings)

axisbench_test(test_report bench/test_report.cpp)
target_link_libraries(test_report PRIVATE axisbench_bench)

# Reliability: fuzz targets and their replay test, fault tests.
add_subdirectory(fuzz)
axisbench_test(test_faults faults/test_fault_matrix.cpp faults/test_bus_faults.cpp
  faults/test_recorder_and_files.cpp)
target_link_libraries(test_faults PRIVATE axisbench_bench)
axisbench_test(test_config_errors faults/test_config_errors.cpp)
target_link_libraries(test_config_errors PRIVATE axisbench_bench)

axisbench_test(test_tune bench/test_tune.cpp)
target_link_libraries(test_tune PRIVATE axisbench_bench)
axisbench_test(test_tune_search bench/test_tune_search.cpp)
target_link_libraries(test_tune_search PRIVATE axisbench_bench)

axisbench_test(test_identify bench/test_identify.cpp)
target_link_libraries(test_identify PRIVATE axisbench_bench)

# The live view: ring, HTTP, WebSocket, stop token, a stalled client.
axisbench_test(test_live bench/test_live.cpp)
target_link_libraries(test_live PRIVATE axisbench_bench Boost::headers)
# ... and in a real browser: headless Chromium driven by selenium (python3 script) against a
# real-clock `run --live`; `ctest -L browser` selects it. Its screenshots: test-output/live_browser.
add_test(NAME LiveBrowser.PlotAdvancesAndStopSpoolsDown
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/bench/test_live_browser.py
          --axisbench $<TARGET_FILE:axisbench> --out ${CMAKE_BINARY_DIR}/test-output/live_browser)
set_tests_properties(LiveBrowser.PlotAdvancesAndStopSpoolsDown PROPERTIES LABELS "browser;live"
  TIMEOUT 600)

# Bad input refused before anything spins: the command line, in-process.
axisbench_test(test_cli_input bench/test_cli_input.cpp)
target_link_libraries(test_cli_input PRIVATE axisbench_bench)
# Session folders, disk space, report and decode on bad input.
axisbench_test(test_session_files bench/test_session_files.cpp LABELS exec)
target_link_libraries(test_session_files PRIVATE axisbench_bench)
target_compile_definitions(test_session_files PRIVATE AXISBENCH_BINARY="$<TARGET_FILE:axisbench>")
add_dependencies(test_session_files axisbench)

# README.md's layering, checked on the sources and the CMake link graph (scripts/check-layers.sh),
# and the check itself: each kind of violation, planted in a copy of the sources, is refused.
add_test(NAME Layout.IncludesRunDownTheLayers COMMAND ${CMAKE_SOURCE_DIR}/scripts/check-layers.sh)
# No function past a screen (60 lines) in the product's code but the declarative tables, and
# the check itself can fail (20 lines: the control layer has functions longer than that).
add_test(NAME Layout.NoFunctionPastAScreen COMMAND ${CMAKE_SOURCE_DIR}/scripts/long-functions.sh --check)
add_test(NAME Layout.LongFunctionCheckRefusesALongFunction
  COMMAND ${CMAKE_SOURCE_DIR}/scripts/long-functions.sh --check -n 20 control)
set_tests_properties(Layout.LongFunctionCheckRefusesALongFunction PROPERTIES
  PASS_REGULAR_EXPRESSION "function\\(s\\) over 20 lines: split them")
add_test(NAME Layout.CheckRefusesEachViolation
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/layout/check_layers_test.sh ${CMAKE_SOURCE_DIR})
# Label `source`: they read the sources, not the build, so a sanitizer build's run (.ci/run's
# ASan stage) leaves them to the release suite.
set_tests_properties(Layout.IncludesRunDownTheLayers Layout.NoFunctionPastAScreen
  Layout.LongFunctionCheckRefusesALongFunction Layout.CheckRefusesEachViolation
  control.LadrcReference.CsvIsWhatTheReferenceWrites
  control.LadrcReference.LagCsvIsWhatTheReferenceWrites PROPERTIES LABELS source)
axisbench_test(test_session_profiles bench/test_session_profiles.cpp)
target_link_libraries(test_session_profiles PRIVATE axisbench_bench)
axisbench_test(test_prearm_hazards bench/test_prearm_hazards.cpp)
target_link_libraries(test_prearm_hazards PRIVATE axisbench_bench)
# The SocketCAN interface checks at the command line: `--can lo`, a missing name,
# can.bitrate out of range, the busiest step's frame count.
axisbench_test(test_can_interface bench/test_can_interface.cpp)
target_link_libraries(test_can_interface PRIVATE axisbench_bench)

# Commissioning: nodes, param, --assign and the interface lock against the built-in
# emulator's firmware profiles on the virtual clock.
axisbench_test(test_commissioning PREFIX commissioning. commissioning/test_commissioning.cpp)
target_link_libraries(test_commissioning PRIVATE axisbench_bench)
# The day-one path of docs/rig-setup.md on boards that stay powered (factory boards allocated
# 124/125 and followed by unique ID, boards numbered elsewhere rebound, a bound ID held by another
# board refused), and the AP_Periph facts the bench meets there (the Allocation/GetNodeInfo quirk,
# FORMAT_VERSION, the sensor broadcasts).
axisbench_test(test_day_one PREFIX commissioning. commissioning/test_day_one.cpp
  commissioning/test_periph_facts_bench.cpp)
target_link_libraries(test_day_one PRIVATE axisbench_bench)

# docs/rig-setup.md, run: every ```console block's commands against the built-in
# emulator, each checked for its exit status and the output the page shows. Every command of
# README.md and the other docs/*.md run or listed as not run, with the reason
# (test_doc_commands.cpp); one figure of each generated page made again (test_doc_figures.cpp).
axisbench_test(test_docs PREFIX docs. docs/test_rig_setup.cpp docs/test_doc_commands.cpp
               docs/test_doc_figures.cpp)
target_link_libraries(test_docs PRIVATE axisbench_bench)
target_compile_definitions(test_docs PRIVATE AXISBENCH_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

# The programs labelled `arch`: what can differ on another architecture (byte order and
# alignment in the codecs, floating point in the controllers and the emulator, the memory model
# under the recorder's and the bus's threads). scripts/cross-arm64.sh builds this target and
# runs `ctest -L arch` under qemu.
get_property(arch_tests GLOBAL PROPERTY AXISBENCH_ARCH_TESTS)
add_custom_target(arch_tests)
add_dependencies(arch_tests ${arch_tests})
