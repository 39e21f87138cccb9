"""Plant simulation node of the torsion bench: m-inertia chain with optional DC-motor electrics, lockstep or free-running, publishes /clock."""
