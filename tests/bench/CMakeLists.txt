# Benchmarks: programs that print measured figures (never timed unit tests).
# `cmake --build build --target bench` builds them all and runs them.
add_custom_target(bench)
