"""The paper's math, pure numpy/numba, no I/O.

Modules:
    params     -- frozen parameter sets for law (41) and the Olfati-Saber baseline
    kernels    -- sigma-norm, bump, w1, potentials and their gradients (elementwise)
    ufuncs     -- the same as numpy ufuncs (tests, energy logs, plots)
    structure  -- structure matrix Xi, checkerboard blocks, slot offsets, topology (42)
    ltm        -- light transmission model (reference numpy implementation)
    neighbors  -- cell-list (spatial hash) neighbour search, O(N) per step
    law        -- control law (41) as a compiled kernel over an observation set
    detour     -- group-level planner: slot offsets for give-way lanes and detours
    olfati     -- Olfati-Saber Algorithm 3 baseline kernel
    energy     -- energy terms of (51)
    metrics    -- Table I indicators
"""

__all__: list[str] = []
