"""The command-filtered adaptive NN controller: core ``law`` and node ``controller_node``."""
