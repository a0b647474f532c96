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
pkg_check_modules(JANSSON REQUIRED IMPORTED_TARGET jansson)
pkg_check_modules(OPENEXR REQUIRED IMPORTED_TARGET OpenEXR)
pkg_check_modules(PNG REQUIRED IMPORTED_TARGET libpng)

# ---- formats/: readers and writers; includes nothing of pipeline/ ----
set(KILN_FORMATS_SOURCES
  formats/error.c
  # formats: manifest
  formats/json.c
  formats/manifest.c
  # formats: gltf
  formats/gltf.cpp
  formats/scene.c
  # formats: exr
  formats/exr.c
  pipeline/sky.c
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

# ---- pipeline/: the build engine and the bake stages ----
set(KILN_PIPELINE_SOURCES
  # pipeline: flatten
  pipeline/hash.c
  pipeline/map.c
  pipeline/flatten.c
  # pipeline: bake
  pipeline/bake_threads.c
  pipeline/surfel.c
  pipeline/bvh.c
  pipeline/direct.c
  pipeline/lists.c
  pipeline/bake_cpu.c
  pipeline/settings.c
  pipeline/vk.c
  pipeline/bake_vk.c
  pipeline/varres.c
  pipeline/atlas.c
  pipeline/seam.c
  pipeline/volbake.c
  pipeline/index.c
  pipeline/deps.c
  pipeline/gather.c
  pipeline/inputs.c
  pipeline/key.c
  pipeline/plan.c
  pipeline/output.c
  # pipeline: build
  pipeline/statcache.c
  pipeline/buildlog.c
  pipeline/cache.c
  pipeline/lock.c
  pipeline/blend.c
  pipeline/explain.c
  pipeline/build.c
)

# --- varres-fill (helper) ---
list(APPEND KILN_PIPELINE_SOURCES pipeline/validity.c)
# --- end ---
add_library(kilnlib STATIC ${KILN_FORMATS_SOURCES} ${KILN_PIPELINE_SOURCES})
target_include_directories(kilnlib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(kilnlib PUBLIC PkgConfig::JANSSON PkgConfig::OPENEXR
  PkgConfig::PNG OpenSSL::Crypto draco::draco Threads::Threads m)
# pipeline: bake (Vulkan shaders, embedded SPIR-V)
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
)
target_link_libraries(kiln PRIVATE kilnlib)

enable_testing()
add_subdirectory(tests)
add_subdirectory(bench)
