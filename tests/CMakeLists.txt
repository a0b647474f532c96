# Tests: unit tests per module (C programs linking kilnlib), scenario tests (shell scripts in
# tup's style, tests/scenario/*.sh), oracle tests for the light. All run by ctest.
set(KILN_TEST_DATA ${CMAKE_CURRENT_SOURCE_DIR}/data)

# kiln_unit_test(NAME SOURCES...): one executable per test, run from the build dir with the
# data folder and the kiln binary passed in the environment.
function(kiln_unit_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE kilnlib)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES ENVIRONMENT
    "KILN_TEST_DATA=${KILN_TEST_DATA};KILN_SOURCE_DIR=${PROJECT_SOURCE_DIR};KILN_BIN=$<TARGET_FILE:kiln>")
endfunction()

# A full disk under chosen files, for scenario tests (LD_PRELOAD; tests/enospc_preload.c).
# Not instrumented: it must load before anything else, sanitizer runtime included.
add_library(enospc_preload SHARED enospc_preload.c)
target_compile_options(enospc_preload PRIVATE -fno-sanitize=all)
target_link_options(enospc_preload PRIVATE -fno-sanitize=all)
target_link_libraries(enospc_preload PRIVATE dl)

# kiln_scenario_test(NAME SCRIPT): a shell scenario test run with the kiln binary.
function(kiln_scenario_test name script)
  add_test(NAME ${name} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/${script})
  set_tests_properties(${name} PROPERTIES ENVIRONMENT
    "KILN_TEST_DATA=${KILN_TEST_DATA};KILN_SOURCE_DIR=${PROJECT_SOURCE_DIR};KILN_BIN=$<TARGET_FILE:kiln>;KILN_ENOSPC_PRELOAD=$<TARGET_FILE:enospc_preload>")
endfunction()

# tests: manifest
kiln_unit_test(test_json test_json.c)
kiln_unit_test(test_flatcache test_flatcache.c)
kiln_unit_test(test_scenecache test_scenecache.c)
kiln_unit_test(test_manifest test_manifest.c)
kiln_unit_test(test_key test_key.c)
kiln_unit_test(test_build_state test_build_state.c)
kiln_unit_test(test_remote test_remote.c)
kiln_unit_test(test_nomem test_nomem.c)
# Fuzz harnesses (tests/fuzz/fuzz_<name>.c, scripts/fuzz.sh runs them with libFuzzer). On
# every build each is also linked with fuzz/replay.c and run by ctest over its regression
# inputs in tests/fuzz/corpus/<name>/ (the crashes fuzzing found, and small seeds).
set(KILN_FUZZ_HARNESSES manifest gltf kvol exr state)
foreach(h ${KILN_FUZZ_HARNESSES})
  add_executable(fuzz_replay_${h} fuzz/fuzz_${h}.c fuzz/replay.c)
  target_link_libraries(fuzz_replay_${h} PRIVATE kilnlib)
  target_include_directories(fuzz_replay_${h} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  add_test(NAME fuzz_corpus_${h} COMMAND fuzz_replay_${h} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus/${h})
endforeach()
option(KILN_FUZZ "Build the libFuzzer harnesses in tests/fuzz (clang only; not run by ctest)" OFF)
if(KILN_FUZZ)
  if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "KILN_FUZZ=ON needs clang (libFuzzer): configure with CC=clang")
  endif()
  # coverage instrumentation for the library under test, the fuzzer driver for the harness
  foreach(l ${KILN_LAYERS})
    target_compile_options(${l} PRIVATE -fsanitize=fuzzer-no-link,address,undefined)
  endforeach()
  foreach(h ${KILN_FUZZ_HARNESSES})
    add_executable(fuzz_${h} fuzz/fuzz_${h}.c)
    target_compile_options(fuzz_${h} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_options(fuzz_${h} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(fuzz_${h} PRIVATE kilnlib)
    target_include_directories(fuzz_${h} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  endforeach()
endif()
# tests: gltf
kiln_unit_test(test_gltf test_gltf.c)
# tests: flatten
kiln_unit_test(test_flatten test_flatten.c)
kiln_unit_test(test_cli test_cli.c)
# tests: bake
kiln_unit_test(test_bake_cpu test_bake_cpu.c)
kiln_unit_test(test_bake_vk test_bake_vk.c oracle/scenes.c)
set_property(TEST test_bake_vk APPEND PROPERTY ENVIRONMENT
  "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan_vulkan.supp")
kiln_unit_test(test_bake_stages test_bake_stages.c)
# tests: the time-left estimates of one bake and of the whole build (progress.h, build/eta.h)
kiln_unit_test(test_build_eta test_build_eta.c)
# tests: oracle
find_package(embree 3 REQUIRED)
kiln_unit_test(test_oracle test_oracle.c oracle/pathtracer.c oracle/scenes.c)
target_link_libraries(test_oracle PRIVATE embree)
kiln_unit_test(test_oracle_vs_bake test_oracle_vs_bake.c oracle/pathtracer.c oracle/scenes.c)
target_link_libraries(test_oracle_vs_bake PRIVATE embree)
kiln_unit_test(test_oracle_world test_oracle_world.c oracle/pathtracer.c oracle/compare.c)
target_link_libraries(test_oracle_world PRIVATE embree)
kiln_unit_test(test_seams test_seams.c oracle/pathtracer.c oracle/compare.c)
target_link_libraries(test_seams PRIVATE embree)
# tests: reflection probes and cubemap normalization (against the path tracer)
kiln_unit_test(test_probe test_probe.c oracle/pathtracer.c oracle/scenes.c)
target_link_libraries(test_probe PRIVATE embree)
# tests: fog in the bake (against closed forms and the path tracer's media)
kiln_unit_test(test_fog test_fog.c oracle/pathtracer.c oracle/scenes.c)
target_link_libraries(test_fog PRIVATE embree)
# tests: exr
kiln_unit_test(test_exr test_exr.c)
# tests: volume files
kiln_unit_test(test_shmath test_shmath.c)
kiln_unit_test(test_volume test_volume.c)
kiln_unit_test(test_ktx2 test_ktx2.c)
kiln_unit_test(test_sampler test_sampler.c)
# tests: varres
kiln_unit_test(test_varres test_varres.c oracle/pathtracer.c oracle/scenes.c)
target_link_libraries(test_varres PRIVATE embree)
# --- varres-fill (helper) ---
kiln_unit_test(test_validity test_validity.c)
kiln_unit_test(test_varres_world test_varres_world.c oracle/pathtracer.c oracle/compare.c)
target_link_libraries(test_varres_world PRIVATE embree)
# --- end ---
# Vulkan and glslangValidator are required by the build (cmake/shaders.cmake)
add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/gi_sample_test_spv.h
  COMMAND ${KILN_GLSLANG} -V --target-env vulkan1.1 -I${PROJECT_SOURCE_DIR}/shaders
    --vn gi_sample_test_spv -o ${CMAKE_CURRENT_BINARY_DIR}/gi_sample_test_spv.h
    ${CMAKE_CURRENT_SOURCE_DIR}/glsl_sampler_test.comp
  DEPENDS glsl_sampler_test.comp ${PROJECT_SOURCE_DIR}/shaders/gi_sample.glsl
  COMMENT "SPIR-V of shaders/gi_sample.glsl's test")
# the reflection-probe cube layout check: a samplerCubeArray, and one samplerCube per layer
add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/cube_array_test_spv.h
  COMMAND ${KILN_GLSLANG} -V --target-env vulkan1.1
    --vn cube_array_test_spv -o ${CMAKE_CURRENT_BINARY_DIR}/cube_array_test_spv.h
    ${CMAKE_CURRENT_SOURCE_DIR}/cube_sampler_test.comp
  DEPENDS cube_sampler_test.comp
  COMMENT "SPIR-V of the cube map layout test (samplerCubeArray)")
add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/cube_views_test_spv.h
  COMMAND ${KILN_GLSLANG} -V --target-env vulkan1.1 -DKILN_CUBE_VIEWS
    --vn cube_views_test_spv -o ${CMAKE_CURRENT_BINARY_DIR}/cube_views_test_spv.h
    ${CMAKE_CURRENT_SOURCE_DIR}/cube_sampler_test.comp
  DEPENDS cube_sampler_test.comp
  COMMENT "SPIR-V of the cube map layout test (samplerCube views)")
kiln_unit_test(test_glsl_sampler test_glsl_sampler.c ${CMAKE_CURRENT_BINARY_DIR}/gi_sample_test_spv.h
  ${CMAKE_CURRENT_BINARY_DIR}/cube_array_test_spv.h ${CMAKE_CURRENT_BINARY_DIR}/cube_views_test_spv.h)
target_include_directories(test_glsl_sampler PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(test_glsl_sampler PRIVATE Vulkan::Vulkan)
set_property(TEST test_glsl_sampler APPEND PROPERTY ENVIRONMENT
  "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan_vulkan.supp")
# tests: the include rules (scripts/check_layers.py)
kiln_scenario_test(test_layers test_layers.sh)
# tests: the sample world's outputs byte for byte (tests/data/sample_world.sha256)
kiln_scenario_test(sample_digests sample_digests.sh)
# tests: build
file(GLOB KILN_SCENARIO_TESTS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/scenario/t[0-9][0-9][0-9][0-9]-*.sh)
foreach(script ${KILN_SCENARIO_TESTS})
  get_filename_component(tname ${script} NAME_WE)
  kiln_scenario_test(scenario_${tname} ${script})
endforeach()
# the shared cache over HTTP starts nginx; it skips (exit 77) with the reason where nginx
# is not installed or cannot listen on loopback
set_tests_properties(scenario_t0014-remote-cache PROPERTIES SKIP_RETURN_CODE 77)
# the nightly on a one-node Slurm (munge, slurmctld, slurmd) with nginx as the cache; it skips
# (exit 77) with the reason where those are not installed or will not start
set_tests_properties(scenario_t0025-slurm PROPERTIES SKIP_RETURN_CODE 77)
# tests: how far a light without a range reaches (light_cutoff_lux)
kiln_unit_test(test_light_reach test_light_reach.c)
# tests: kiln inspect --png and the voxel size it prints
kiln_unit_test(test_inspect_png test_inspect_png.c)
# tests: what exclude_from_bake, exclude_categories, do_not_bake, bake_only and two_sided do to baked light
kiln_unit_test(test_bake_flags test_bake_flags.c)
# tests: cut-out materials (alphaMode MASK, BLEND) pass their open fraction of the light
kiln_unit_test(test_cutout test_cutout.c)
# tests: scenes exported by Blender 3.4's glTF exporter (tests/data/blender, scripts/blender)
kiln_unit_test(test_blender test_blender.c)
# tests: an engine's loader of the exported files (index.json, KTX2) with gi_sample.glsl on
# lavapipe against kiln sample, on the sample world (issue #23; docs/engine.md). It uses no
# kiln header or library: only the kiln binary, jansson, Vulkan and the shader include.
add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/engine_loader_test_spv.h
  COMMAND ${KILN_GLSLANG} -V --target-env vulkan1.1 -I${PROJECT_SOURCE_DIR}/shaders
    --vn engine_loader_test_spv -o ${CMAKE_CURRENT_BINARY_DIR}/engine_loader_test_spv.h
    ${CMAKE_CURRENT_SOURCE_DIR}/engine_loader_test.comp
  DEPENDS engine_loader_test.comp ${PROJECT_SOURCE_DIR}/shaders/gi_sample.glsl
  COMMENT "SPIR-V of the engine loader test's shader")
add_executable(test_engine_loader test_engine_loader.c ${CMAKE_CURRENT_BINARY_DIR}/engine_loader_test_spv.h)
target_include_directories(test_engine_loader PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(test_engine_loader PRIVATE Vulkan::Vulkan PkgConfig::JANSSON m dl)
add_test(NAME test_engine_loader COMMAND test_engine_loader)
set_tests_properties(test_engine_loader PROPERTIES ENVIRONMENT
  "KILN_SOURCE_DIR=${PROJECT_SOURCE_DIR};KILN_BIN=$<TARGET_FILE:kiln>;LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan_vulkan.supp")
# tests: the KTX2 files read and written back by ktx-parse (npm), installed into the build
# folder on the first run; skipped (77) without node and npm or a reachable npm registry
add_test(NAME ktx_parse COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/ktx_parse.sh)
set_tests_properties(ktx_parse PROPERTIES SKIP_RETURN_CODE 77 ENVIRONMENT
  "KILN_SOURCE_DIR=${PROJECT_SOURCE_DIR};KILN_BIN=$<TARGET_FILE:kiln>;KILN_NPM_PREFIX=${CMAKE_CURRENT_BINARY_DIR}/npm")
# tests: kiln debug surfels (a glTF point cloud, parsed back here and checked by the Khronos
# glTF validator, npm gltf-validator, installed into the build folder where node and npm are:
# otherwise that part is skipped and says why) and kiln debug lists (the list texture's PNG)
kiln_unit_test(test_debug test_debug.c)
set_property(TEST test_debug APPEND PROPERTY ENVIRONMENT
  "KILN_NPM_PREFIX=${CMAKE_CURRENT_BINARY_DIR}/npm")
# both install into that one npm prefix: never at once (two npm installs there clobber each
# other's node_modules, and one test then finds its module missing)
set_tests_properties(test_debug ktx_parse PROPERTIES RESOURCE_LOCK npm_prefix)
# tests: kiln render (a furnace uniform within 0.5% per pixel, a sunlit ground and its shadow
# against a hand-made camera, kiln sample's GI and the analytic sun, the other views, --camera)
kiln_unit_test(test_render test_render.c)
