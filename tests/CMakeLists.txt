find_package(GTest REQUIRED)

# Shared test support, in two parts so that a test links only what it tests:
#  - regist3r_test_golden (Vulkan-free): golden-case lookup, comparison measures, main();
#  - regist3r_test_vulkan: a Vulkan context with the Khronos validation layer that
#    fails the run on any message.
add_library(regist3r_test_golden STATIC support/golden.cpp support/test_main.cpp)
target_include_directories(regist3r_test_golden PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(regist3r_test_golden PUBLIC GTest::gtest)
target_compile_definitions(regist3r_test_golden PUBLIC
  REGIST3R_DEFAULT_GOLDEN_DIR="${REGIST3R_DEFAULT_GOLDEN_DIR}"
  REGIST3R_BINARY="$<TARGET_FILE:regist3r>"
  REGIST3R_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  REGIST3R_PROJECT_VERSION="${PROJECT_VERSION}")
add_library(regist3r_test_vulkan STATIC support/vulkan_env.cpp)
target_link_libraries(regist3r_test_vulkan PUBLIC regist3r_test_golden regist3r_runtime)

# One executable (and one ctest entry) per tests/test_*.cpp, linked with the
# rooms it tests. CLI tests also depend on the `regist3r` binary they start.
function(r3_test name)
  cmake_parse_arguments(T "CLI" "" "LIBS" ${ARGN})
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${T_LIBS} regist3r_test_golden)
  if(T_CLI)
    add_dependencies(${name} regist3r)
  endif()
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES TIMEOUT 1800)
endfunction()

# core/, model/checkpoint, model/architecture: no Vulkan.
r3_test(test_dtype LIBS regist3r_core)
r3_test(test_pickle LIBS regist3r_checkpoint)
r3_test(test_safetensors LIBS regist3r_checkpoint)
r3_test(test_checkpoint LIBS regist3r_checkpoint)
r3_test(test_checkpoint_config LIBS regist3r_checkpoint)
r3_test(test_checkpoint_hostile LIBS regist3r_checkpoint)
r3_test(test_checkpoint_fuzz LIBS regist3r_checkpoint)
r3_test(test_checkpoint_cli CLI LIBS regist3r_checkpoint)

# runtime/: the Vulkan runtime and one test per kernel.
foreach(t test_runtime test_tuning test_linear test_attention test_layer_norm test_rope2d test_elementwise
          test_patch_embed test_conv2d test_conv_transpose test_dpt_ops test_postprocess)
  r3_test(${t} LIBS regist3r_test_vulkan)
endforeach()
r3_test(test_dpt_head_golden LIBS regist3r_test_vulkan regist3r_checkpoint)

# model/: the networks on the device.
r3_test(test_device_weights LIBS regist3r_model regist3r_test_vulkan)
r3_test(test_network_golden LIBS regist3r_model regist3r_test_vulkan)
r3_test(test_network_reuse LIBS regist3r_model regist3r_test_vulkan)
r3_test(test_weight_schema LIBS regist3r_model regist3r_test_vulkan)
r3_test(test_forward_cli CLI LIBS regist3r_checkpoint)
r3_test(test_device_cli CLI LIBS regist3r_checkpoint)

# pipeline/image, pipeline/geometry, pipeline/export, pipeline/evaluation: CPU only.
r3_test(test_preprocess LIBS regist3r_image regist3r_checkpoint)
r3_test(test_image_decoding LIBS regist3r_image PNG::PNG)
r3_test(test_affinity LIBS regist3r_geometry regist3r_checkpoint)
r3_test(test_tree LIBS regist3r_geometry regist3r_checkpoint)
r3_test(test_forest LIBS regist3r_geometry)
r3_test(test_k_medoids LIBS regist3r_geometry)
r3_test(test_pose_ensemble LIBS regist3r_large_scene)
r3_test(test_keyframes LIBS regist3r_large_scene nlohmann_json::nlohmann_json)
r3_test(test_focal LIBS regist3r_geometry regist3r_checkpoint)
r3_test(test_alignment LIBS regist3r_geometry regist3r_architecture regist3r_checkpoint)
r3_test(test_pnp LIBS regist3r_geometry regist3r_evaluation regist3r_checkpoint)
r3_test(test_export LIBS regist3r_export regist3r_evaluation)
# The streamed output folder against the in-memory reference (tests/support/reference_export.h).
r3_test(test_streamed_export LIBS regist3r_pipeline nlohmann_json::nlohmann_json)
r3_test(test_metrics LIBS regist3r_evaluation)
r3_test(test_point_registration LIBS regist3r_geometry)
r3_test(test_eval_readers LIBS regist3r_evaluation)
r3_test(test_scene_exports LIBS regist3r_export regist3r_evaluation)

# pipeline/: the reconstruction end to end.
r3_test(test_pipeline_golden CLI LIBS regist3r_pipeline regist3r_test_vulkan)
r3_test(test_pipeline_oracle LIBS regist3r_pipeline regist3r_evaluation)
r3_test(test_large_scene_oracle LIBS regist3r_pipeline regist3r_evaluation)
r3_test(test_large_scene_golden LIBS regist3r_pipeline regist3r_test_vulkan nlohmann_json::nlohmann_json)
r3_test(test_large_scene_cli CLI LIBS regist3r_checkpoint nlohmann_json::nlohmann_json)
r3_test(test_reconstruct_cli CLI LIBS regist3r_pipeline)
r3_test(test_options LIBS regist3r_pipeline regist3r_test_vulkan)
r3_test(test_progress LIBS regist3r_pipeline)
r3_test(test_export_cli CLI LIBS regist3r_pipeline)
r3_test(test_eval_cli CLI LIBS regist3r_pipeline regist3r_evaluation)
r3_test(test_viewer_browser CLI LIBS regist3r_pipeline)

# pipeline/run: the state of a run on disk (manifest, result store).
r3_test(test_run_state LIBS regist3r_run)
r3_test(test_resume_cli CLI LIBS regist3r_run)
# pipeline/distribution: the subtree split over devices and ranks.
r3_test(test_subtree_split LIBS regist3r_distribution)
r3_test(test_distribution LIBS regist3r_distribution)
target_compile_definitions(test_distribution PRIVATE REGIST3R_MPIEXEC="${REGIST3R_MPIEXEC}")
r3_test(test_distributed_cli CLI LIBS regist3r_checkpoint regist3r_distribution)
target_compile_definitions(test_distributed_cli PRIVATE REGIST3R_MPIEXEC="${REGIST3R_MPIEXEC}")
# ASMK retrieval: numpy pickles and the head and ASMK on the host, then against the official Retriever.
r3_test(test_numpy_pickle LIBS regist3r_checkpoint)
r3_test(test_asmk LIBS regist3r_retrieval regist3r_retrieval_head)
r3_test(test_retrieval_golden LIBS regist3r_pipeline regist3r_test_vulkan)
r3_test(test_retrieve_cli CLI LIBS regist3r_pipeline)

# The scene exports' read-back checks (tests/support/scene_files.h) run the Khronos
# glTF validator that scripts/setup.sh installs with npm into the build folder.
foreach(t test_scene_exports test_export_cli)
  target_compile_definitions(${t} PRIVATE REGIST3R_GLTF_VALIDATOR_MODULES="${CMAKE_BINARY_DIR}/node/node_modules"
                             REGIST3R_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endforeach()

# Every tests/test_*.cpp must be listed above (a new file otherwise never runs).
file(GLOB TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  if(NOT TARGET ${name})
    message(FATAL_ERROR "tests/${name}.cpp is not listed in tests/CMakeLists.txt: add an r3_test() line with the rooms it tests")
  endif()
endforeach()
