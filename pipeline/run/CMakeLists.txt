# The state of a run on disk, inside its DIR.partial folder: the manifest that
# binds it to its inputs, checkpoints and settings (so --resume can refuse a
# mismatch), and the memory-mapped store of per-image results.
find_package(OpenSSL REQUIRED)  # SHA-256 of the input files (libssl-dev)
file(GLOB RUN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_run STATIC ${RUN_SOURCES})
target_link_libraries(regist3r_run PUBLIC regist3r_core Eigen3::Eigen PRIVATE OpenSSL::Crypto nlohmann_json::nlohmann_json)
