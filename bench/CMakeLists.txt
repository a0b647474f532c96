# Benchmarks print figures side by side with a peer; they are never part of pass/fail.
# bench: targets
