"""neat-python's built-in functions: their numpy versions (`evolve.runtime.neat`) and their codes.

The numpy operations live in `evolve.runtime`, where a policy file's NEAT network runs without
neat-python; here each of neat-python's own functions is mapped to its index in
`ACTIVATION_NAMES` or `AGGREGATION_NAMES`, the code a compiled genome stores.
"""

import neat.activations
import neat.aggregations

from evolve.runtime.neat import ACTIVATION_NAMES, AGGREGATION_NAMES

ACTIVATION_CODES = {
    getattr(neat.activations, f"{name}_activation"): code
    for code, name in enumerate(ACTIVATION_NAMES)
}
AGGREGATION_CODES = {
    getattr(neat.aggregations, f"{name}_aggregation"): code
    for code, name in enumerate(AGGREGATION_NAMES)
}

__all__ = ["ACTIVATION_CODES", "ACTIVATION_NAMES", "AGGREGATION_CODES", "AGGREGATION_NAMES"]
