// Evaluation tests: being written (helper matcher).
