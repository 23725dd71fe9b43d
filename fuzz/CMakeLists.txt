# libFuzzer target over the checkpoint readers (-DREGIST3R_FUZZ=ON, clang only).
# The Vulkan-free rooms the readers live in (core/, model/architecture,
# model/checkpoint) are compiled into the target with coverage and sanitizers;
# the seeded mutation test tests/test_checkpoint_fuzz.cpp covers the same code in CI.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "REGIST3R_FUZZ needs clang: configure with -DCMAKE_CXX_COMPILER=clang++")
endif()
file(GLOB FUZZ_READERS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/core/*.cpp ${CMAKE_SOURCE_DIR}/model/architecture/*.cpp
     ${CMAKE_SOURCE_DIR}/model/checkpoint/*.cpp)
add_executable(fuzz_checkpoint fuzz_checkpoint.cpp ${FUZZ_READERS})
target_include_directories(fuzz_checkpoint PRIVATE ${CMAKE_SOURCE_DIR})
target_compile_options(fuzz_checkpoint PRIVATE -g -fsanitize=fuzzer,address,undefined)
target_link_options(fuzz_checkpoint PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_libraries(fuzz_checkpoint PRIVATE nlohmann_json::nlohmann_json Threads::Threads)
