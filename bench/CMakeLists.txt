# Benchmarks print figures side by side with a peer; they are never part of pass/fail.
# bench: targets
add_executable(bench_bake_vk bench_bake_vk.c ../tests/oracle/scenes.c)
target_link_libraries(bench_bake_vk PRIVATE kilnlib)
target_include_directories(bench_bake_vk PRIVATE ${PROJECT_SOURCE_DIR}/tests)
add_executable(bench_flatten bench_flatten.c)
target_link_libraries(bench_flatten PRIVATE kilnlib)
find_package(embree 3 REQUIRED)
add_executable(bench_bake bench_bake.c ../tests/oracle/pathtracer.c ../tests/oracle/compare.c)
target_link_libraries(bench_bake PRIVATE kilnlib embree)
add_executable(bench_varres bench_varres.c ../tests/oracle/pathtracer.c ../tests/oracle/compare.c)
target_link_libraries(bench_varres PRIVATE kilnlib embree)
