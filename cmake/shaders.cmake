# shaders.cmake - the Vulkan baker's compute shaders: compiled by glslangValidator at build
# time to SPIR-V and embedded as uint32 arrays (glslangValidator --vn writes the C header), so
# nothing is looked up at run time. Included after kiln_bake is defined.
find_package(Vulkan REQUIRED)
find_program(KILN_GLSLANG glslangValidator REQUIRED)

set(KILN_BAKE_SHADERS direct outgoing project scan scatter sort link_surfels
  link_points gather_surfels gather_points)
set(KILN_SPV_DIR ${CMAKE_CURRENT_BINARY_DIR}/spv)
file(MAKE_DIRECTORY ${KILN_SPV_DIR})
set(KILN_SPV_HEADERS)
foreach(s ${KILN_BAKE_SHADERS})
  set(out ${KILN_SPV_DIR}/spv_${s}.h)
  add_custom_command(OUTPUT ${out}
    COMMAND ${KILN_GLSLANG} -V --target-env vulkan1.1 --quiet --vn kp_spv_${s}
      -I${CMAKE_CURRENT_SOURCE_DIR}/shaders -o ${out} ${CMAKE_CURRENT_SOURCE_DIR}/shaders/${s}.comp
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/shaders/${s}.comp ${CMAKE_CURRENT_SOURCE_DIR}/shaders/bake_common.glsl
    COMMENT "glslang: shaders/${s}.comp"
    VERBATIM)
  list(APPEND KILN_SPV_HEADERS ${out})
endforeach()
add_custom_target(kiln_spv DEPENDS ${KILN_SPV_HEADERS})
add_dependencies(kiln_bake kiln_spv)
target_sources(kiln_bake PRIVATE ${KILN_SPV_HEADERS})
target_include_directories(kiln_bake PRIVATE ${KILN_SPV_DIR})
target_link_libraries(kiln_bake PUBLIC Vulkan::Vulkan)
