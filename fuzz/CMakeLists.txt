# libFuzzer target over the checkpoint readers (-DREGIST3R_FUZZ=ON, clang only).
# The readers are compiled into the target with coverage and sanitizers; the
# seeded mutation test tests/test_checkpoint_fuzz.cpp covers the same code in CI.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "REGIST3R_FUZZ needs clang: configure with -DCMAKE_CXX_COMPILER=clang++")
endif()
set(FUZZ_READERS checkpoint.cpp file_map.cpp host_tensor.cpp model_config.cpp model_description.cpp pickle.cpp
    pth_file.cpp pth_zip.cpp safetensors.cpp)
list(TRANSFORM FUZZ_READERS PREPEND ${CMAKE_SOURCE_DIR}/model/)
add_executable(fuzz_checkpoint fuzz_checkpoint.cpp ${FUZZ_READERS})
target_include_directories(fuzz_checkpoint PRIVATE ${CMAKE_SOURCE_DIR})
target_compile_options(fuzz_checkpoint PRIVATE -g -fsanitize=fuzzer,address,undefined)
target_link_options(fuzz_checkpoint PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_libraries(fuzz_checkpoint PRIVATE nlohmann_json::nlohmann_json)
