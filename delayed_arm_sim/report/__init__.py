"""From a recording to the paper's numbers and figures: ``delayed-arm report``."""
