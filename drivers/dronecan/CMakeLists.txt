# axisbench_dronecan: the pure DroneCAN (UAVCAN v0) codec. No sockets, no clock, no threads, no
# logging; time comes in with each frame. Depends on axisbench_can only.
add_library(axisbench_dronecan
  src/transport.cpp
  src/messages.cpp
  src/reassembly.cpp
  src/describe.cpp
  src/protocol.cpp
  src/service_calls.cpp
  src/allocation.cpp)
add_library(axisbench::dronecan ALIAS axisbench_dronecan)
target_include_directories(axisbench_dronecan PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(axisbench_dronecan PUBLIC cxx_std_20)
target_link_libraries(axisbench_dronecan PUBLIC axisbench_can PRIVATE axisbench_warnings)
