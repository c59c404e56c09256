"""The experiment harness: sweeps over runs, the paper's Table I, and the benchmark."""
