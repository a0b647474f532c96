cmake_minimum_required(VERSION 3.25)
project(kiln VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_C_STANDARD 17)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(KILN_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
add_compile_options(-Wall -Wextra -Wshadow)
# Same inputs, same output bytes on every machine: no fused multiply-adds the compiler may or
# may not form (GCC contracts by default where the target has FMA, e.g. aarch64 or -march).
add_compile_options(-ffp-contract=off)
add_compile_definitions(_GNU_SOURCE KILN_VERSION="${PROJECT_VERSION}")
if(KILN_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
find_package(draco REQUIRED)
find_package(OpenSSL REQUIRED)
# the shared cache over HTTP (pipeline/build/remote.c; Debian libcurl4-openssl-dev)
find_package(CURL REQUIRED)
pkg_check_modules(JANSSON REQUIRED IMPORTED_TARGET jansson)
pkg_check_modules(OPENEXR REQUIRED IMPORTED_TARGET OpenEXR)
pkg_check_modules(PNG REQUIRED IMPORTED_TARGET libpng)

# ---- formats/: readers and writers; includes nothing of pipeline/ ----
set(KILN_FORMATS_SOURCES
  formats/error.c
  formats/alloc.c
  # formats: manifest
  formats/json.c
  formats/manifest.c
  # formats: gltf
  formats/gltf.cpp
  formats/scene.c
  # formats: exr
  formats/exr.c
  formats/sky.c
  # formats: volume files
  formats/crc32c.c
  formats/atomic_write.c
  formats/read_file.c
  formats/suggest.c
  formats/compress.c
  formats/volume.c
  formats/ktx2.c
  formats/sampler.c
  formats/png.c
)

# ---- pipeline/: one library per folder, in layer order (pipeline/README.md) ----
# formats < pipeline/common < pipeline/world < pipeline/bake < pipeline/volume < pipeline/view
# < pipeline/build < cmd: a folder links, and includes, only what is below it. scripts/check_layers.py checks
# every #include against that order before anything compiles, so a forbidden include fails
# the build (tests/test_layers.sh checks the checker).
set(KILN_COMMON_SOURCES
  pipeline/common/hash.c
  pipeline/common/map.c
  pipeline/common/buf.c
  pipeline/common/sweep.c
)
set(KILN_WORLD_SOURCES
  pipeline/world/flatten.c
  pipeline/world/flatcache.c
  pipeline/world/scenecache.c
  pipeline/world/index.c
  pipeline/world/deps.c
  pipeline/world/inputs.c
)
set(KILN_BAKE_SOURCES
  pipeline/bake/bake_threads.c
  pipeline/bake/surfel.c
  pipeline/bake/bvh.c
  pipeline/bake/direct.c
  pipeline/bake/fog.c
  pipeline/bake/probe.c
  pipeline/bake/lists.c
  pipeline/bake/settings.c
  pipeline/bake/gather.c
  pipeline/bake/cpu/bake_cpu.c
  pipeline/bake/vulkan/vk.c
  pipeline/bake/vulkan/bake_vk.c
)
set(KILN_VOLUME_SOURCES
  pipeline/volume/varres.c
  pipeline/volume/atlas.c
  pipeline/volume/seam.c
  pipeline/volume/validity.c
  pipeline/volume/blend.c
  pipeline/volume/output.c
  pipeline/volume/volbake.c
  pipeline/volume/estimate.c
)
set(KILN_VIEW_SOURCES
  pipeline/view/render.c
)
set(KILN_BUILD_SOURCES
  pipeline/build/plan.c
  pipeline/build/planstate.c
  pipeline/build/key.c
  pipeline/build/explain.c
  pipeline/build/statcache.c
  pipeline/build/buildlog.c
  pipeline/build/cache.c
  pipeline/build/remote.c
  pipeline/build/project.c
  pipeline/build/shard.c
  pipeline/build/lock.c
  pipeline/build/build.c
  pipeline/build/eta.c
)

# the include rules, checked before any library compiles
file(GLOB_RECURSE KILN_LAYERED_FILES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/formats/*.c ${CMAKE_CURRENT_SOURCE_DIR}/formats/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/formats/*.h ${CMAKE_CURRENT_SOURCE_DIR}/pipeline/*.c
  ${CMAKE_CURRENT_SOURCE_DIR}/pipeline/*.h ${CMAKE_CURRENT_SOURCE_DIR}/cmd/*.c
  ${CMAKE_CURRENT_SOURCE_DIR}/cmd/*.h)
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/layers.ok
  COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layers.py ${CMAKE_CURRENT_SOURCE_DIR}
  COMMAND ${CMAKE_COMMAND} -E touch ${CMAKE_CURRENT_BINARY_DIR}/layers.ok
  DEPENDS ${KILN_LAYERED_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layers.py
  COMMENT "include rules (scripts/check_layers.py)"
  VERBATIM)
add_custom_target(kiln_layers DEPENDS ${CMAKE_CURRENT_BINARY_DIR}/layers.ok)

add_library(kiln_formats STATIC ${KILN_FORMATS_SOURCES})
target_link_libraries(kiln_formats PUBLIC PkgConfig::JANSSON PkgConfig::OPENEXR PkgConfig::PNG
  draco::draco m)
add_library(kiln_common STATIC ${KILN_COMMON_SOURCES})
target_link_libraries(kiln_common PUBLIC kiln_formats OpenSSL::Crypto)
add_library(kiln_world STATIC ${KILN_WORLD_SOURCES})
target_link_libraries(kiln_world PUBLIC kiln_common Threads::Threads)
add_library(kiln_bake STATIC ${KILN_BAKE_SOURCES})
target_link_libraries(kiln_bake PUBLIC kiln_world Threads::Threads)
add_library(kiln_volume STATIC ${KILN_VOLUME_SOURCES})
target_link_libraries(kiln_volume PUBLIC kiln_bake)
add_library(kiln_view STATIC ${KILN_VIEW_SOURCES})
target_link_libraries(kiln_view PUBLIC kiln_volume)
add_library(kiln_build STATIC ${KILN_BUILD_SOURCES})
target_link_libraries(kiln_build PUBLIC kiln_view CURL::libcurl)
set(KILN_LAYERS kiln_formats kiln_common kiln_world kiln_bake kiln_volume kiln_view kiln_build)
foreach(l ${KILN_LAYERS})
  target_include_directories(${l} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  add_dependencies(${l} kiln_layers)
endforeach()
# everything, for cmd/, tests/ and bench/
add_library(kilnlib INTERFACE)
target_link_libraries(kilnlib INTERFACE kiln_build)
# pipeline/bake/vulkan: the Vulkan shaders, embedded SPIR-V
include(cmake/shaders.cmake)

# ---- cmd/: the kiln executable ----
add_executable(kiln
  cmd/main.c
  cmd/common.c
  cmd/check.c
  cmd/graph.c
  cmd/devices.c
  cmd/sample.c
  cmd/inspect.c
  # cmd: sources
  cmd/build.c
  cmd/remote.c
  cmd/plan.c
  cmd/debug.c
  cmd/render.c
  cmd/report.c
)
target_link_libraries(kiln PRIVATE kilnlib)

enable_testing()
add_subdirectory(tests)
add_subdirectory(bench)
