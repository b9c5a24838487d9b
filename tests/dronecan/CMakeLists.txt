# Unit tests of axisbench_dronecan: bit packing, float16, transport, messages and protocol types
# (golden frames checked against pydronecan and libcanard), reassembly, service and anonymous
# transfers, the service call table, node-ID allocation, description and log decoding.
axisbench_test(test_dronecan
  test_bits_float16.cpp
  test_transport.cpp
  test_messages.cpp
  test_reassembly.cpp
  test_describe.cpp
  test_protocol.cpp
  test_services.cpp
  test_allocation.cpp
  LABELS arch)
target_link_libraries(test_dronecan PRIVATE axisbench_dronecan nlohmann_json::nlohmann_json)
