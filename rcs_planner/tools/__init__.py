"""Tools on the planning layer: the command line, the demo, the experiments and the benchmark."""
