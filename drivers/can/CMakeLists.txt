# axisbench_can: the classic CAN frame type and candump -L log I/O. No sockets here; transports
# live beside this library and depend on it.
add_library(axisbench_can
  src/candump.cpp)
add_library(axisbench::can ALIAS axisbench_can)
target_include_directories(axisbench_can PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(axisbench_can PUBLIC cxx_std_20)
target_link_libraries(axisbench_can PRIVATE axisbench_warnings)
