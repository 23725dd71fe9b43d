# libFuzzer targets (-DREGIST3R_FUZZ=ON, clang only); scripts/fuzz.sh builds and runs them.
#  - fuzz_checkpoint: the checkpoint readers. The Vulkan-free rooms they live in
#    (core/, model/architecture, model/checkpoint) are compiled into the target
#    with coverage and sanitizers; the seeded mutation test
#    tests/test_checkpoint_fuzz.cpp covers the same code in CI.
#  - fuzz_image: the image loader (pipeline/image: probe, decoders, EXIF,
#    preprocessing), compiled in the same way; libjpeg-turbo, libpng and
#    OpenCV are the system libraries (not instrumented).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "REGIST3R_FUZZ needs clang: configure with -DCMAKE_CXX_COMPILER=clang++")
endif()
file(GLOB FUZZ_CORE CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/core/*.cpp)
file(GLOB FUZZ_READERS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/model/architecture/*.cpp
     ${CMAKE_SOURCE_DIR}/model/checkpoint/*.cpp)
file(GLOB FUZZ_IMAGE CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/pipeline/image/*.cpp)

function(r3_fuzz_target name)
  cmake_parse_arguments(F "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${name}.cpp ${F_SOURCES})
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR})
  target_compile_options(${name} PRIVATE -g -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${name} PRIVATE ${F_LIBS} Threads::Threads)
endfunction()

r3_fuzz_target(fuzz_checkpoint SOURCES ${FUZZ_CORE} ${FUZZ_READERS} LIBS nlohmann_json::nlohmann_json Eigen3::Eigen)
r3_fuzz_target(fuzz_image SOURCES ${FUZZ_CORE} ${FUZZ_IMAGE} LIBS Eigen3::Eigen ${OpenCV_LIBS} JPEG::JPEG PNG::PNG)
target_include_directories(fuzz_image SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
