// One libFuzzer executable per target: AXISBENCH_FUZZ_TARGET names the entry point.
#include "fuzz_targets.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return axisbench::fuzz::AXISBENCH_FUZZ_TARGET(data, size);
}
