"""What a trained policy needs to act, in numpy alone: no gymnasium, neat-python or matplotlib.

`mlp` (the forward pass of an MLP), `neat` (neat-python's functions as numpy operations, and a
compiled genome's network), `heads` (network outputs to greedy actions), `observations` (the
normalisation filter) and `policyfile` (the file `evolve export` writes and `load_policy` reads).
evolve's own actors compute with these same functions, so a policy file acts as its champion
does, bit for bit.
"""
