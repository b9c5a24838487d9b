# drivers/: CAN frames and logs (can/), the DroneCAN codec (dronecan/), the rig device layer (devices/).
add_subdirectory(devices)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/can/CMakeLists.txt)
  add_subdirectory(can)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/dronecan/CMakeLists.txt AND NOT AXISBENCH_SKIP_dronecan)
  add_subdirectory(dronecan)
endif()
