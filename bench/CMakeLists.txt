# Benchmarks print figures side by side with a peer; they are never part of pass/fail.
# bench: targets
add_executable(bench_flatten bench_flatten.c)
target_link_libraries(bench_flatten PRIVATE kilnlib)
