# axisbench_rigbus: the rig's devices on the bus (DroneCAN): the bench node that commands the
# ESCs and reads the IMU and ESC Status (and serves the bus: allocation, node info, the node
# registry), and the shared bus parameters (node IDs, indices, priorities, data type IDs,
# rates, role bindings).
add_library(axisbench_rigbus src/bench_node.cpp src/node_directory.cpp src/rate_meter.cpp
  src/rig_bus_params.cpp src/role_map.cpp)
target_include_directories(axisbench_rigbus PUBLIC include)
target_link_libraries(axisbench_rigbus PUBLIC axisbench_dronecan axisbench_transport
  axisbench_devices PRIVATE axisbench_warnings fmt::fmt)
# The version the bench gives in its GetNodeInfo response.
target_compile_definitions(axisbench_rigbus PRIVATE
  AXISBENCH_VERSION_MAJOR=${PROJECT_VERSION_MAJOR} AXISBENCH_VERSION_MINOR=${PROJECT_VERSION_MINOR})
