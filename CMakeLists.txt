cmake_minimum_required(VERSION 3.22)
project(regist3r_vk LANGUAGES CXX VERSION 0.1.0)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
add_compile_options(-Wall -Wextra -Wno-unused-parameter -Wno-missing-field-initializers)

option(REGIST3R_BUILD_TESTS "Build the GoogleTest suite" ON)
option(REGIST3R_FUZZ "Build libFuzzer targets (needs clang)" OFF)

find_package(Vulkan REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
find_package(JPEG REQUIRED)  # libjpeg-turbo: strict JPEG decoding (pipeline/image)
find_package(PNG REQUIRED)   # libpng: strict PNG decoding (pipeline/image)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
# nanoflann (header only, libnanoflann-dev): only `regist3r bench eval` uses it, to
# time it against our k-d tree (pipeline/geometry/kd_tree3.h), which the metrics use.
find_path(NANOFLANN_INCLUDE_DIR nanoflann.hpp REQUIRED)
find_program(GLSLC glslc REQUIRED)

# Golden data default: ../shared/golden beside the checkout (REGIST3R_GOLDEN_DIR overrides at run time).
set(REGIST3R_DEFAULT_GOLDEN_DIR "${CMAKE_SOURCE_DIR}/../shared/golden")

add_subdirectory(core)
add_subdirectory(shaders)
add_subdirectory(runtime)
add_subdirectory(model)
add_subdirectory(pipeline)
add_subdirectory(tools)
add_subdirectory(examples)
if(REGIST3R_FUZZ)
  add_subdirectory(fuzz)
endif()
if(REGIST3R_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
