# axisbench_rigbus: the rig's devices on the bus (DroneCAN): the bench node that commands the
# ESCs and reads the IMU and ESC Status, and the shared bus parameters (node IDs, indices,
# priorities, data type IDs, rates).
add_library(axisbench_rigbus src/bench_node.cpp src/rate_meter.cpp)
target_include_directories(axisbench_rigbus PUBLIC include)
target_link_libraries(axisbench_rigbus PUBLIC axisbench_dronecan axisbench_transport
  axisbench_devices PRIVATE axisbench_warnings)
