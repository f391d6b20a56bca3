"""A study from Python, top to bottom: define it, see its cost, run it, grow it, map it, and
analyse it (sensitivity, comparison with another seed, basins, where to refine).

    python examples/notebook.py [OUTPUT_DIR]      # default: a fresh temporary folder

Each step is a notebook cell; the study is tiny (2 x 2 cells, about ten seconds on 2 cores).
``tests/test_examples.py`` runs this file.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import gearsweep

# 1. A study as the tables of a study file (docs/study.md); Study.from_file(path) reads one.
tables = {
    "name": "notebook",
    "seed": 1,
    "replicates": 4,
    "model": {"n_max": 6},
    "grid": {"D": [1.3, 1.7], "load": [0.0, 150.0]},
    "random": {"mesh_damping": {"dist": "uniform", "low": 2000.0, "high": 3000.0}},
    "integration": {"warmup_periods": 3, "record_periods": 3, "part_size": 8},
}
study = gearsweep.Study(tables)
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp()) / "notebook"

# 2. Its cost, nothing written.
cost = study.plan(out)
print(f"plan: {cost['instances']} instances, {cost['instance_steps']} steps, {cost['parts']} parts")
print(f"estimated kernel time: {cost['estimated_seconds']:.2g} s")

# 3. Run it; .status() says how far the folder is.
study.run(output=out)
print(f"status: {study.status(out)['instances_done']} instances done")

# 4. More replicates: the same study with replicates = 16 appends the new ones.
bigger = gearsweep.Study(dict(tables, replicates=16))
print(f"to add: {bigger.plan(out)['todo_instances']} instances")
bigger.run(output=out)

# 5. The map: per (D, load) cell k, n, p = P(irregular) and its Wilson 95 % interval.
table = gearsweep.maps(out, axes=["D", "load"])
print(table[["D", "load", "k", "n", "p", "lo", "hi"]].to_string(index=False))

# 6. Medians of a statistic per cell, and the instance table with units.
rms = gearsweep.maps(out, axes=["D"], of="dte_rms", n_boot=200)
rms[["median", "lo", "hi"]] *= 1e6  # [m] -> [µm]
print(rms[["facet", "D", "median", "lo", "hi", "n"]].to_string(index=False))
frame = gearsweep.open_table(out)
print(f"{len(frame)} rows; dte_rms in {frame.attrs['units']['dte_rms']}")

# 7. Sensitivity of P(irregular) to every varied parameter (PAWN excess over a permutation null).
indices = gearsweep.sensitivity(out, of="irregular", resamples=50, permutations=99)
excess = indices[indices["index"] == "pawn_excess"]
print(excess[["parameter", "value", "low", "high", "p"]].to_string(index=False))

# 8. The same design with another seed: P(irregular) of B - A per cell, Newcombe interval.
other = gearsweep.Study(dict(tables, name="reseeded", seed=2, replicates=16))
again = other.run(output=out.parent / "reseeded")
diff = gearsweep.compare(out, again).table
print(diff[["D", "load", "p_a", "p_b", "dp", "dp_low", "dp_high"]].to_string(index=False))

# 9. Coexisting attractors: basin stability of the safe ones per cell.
found = gearsweep.basins(out)
print(found.cells[["D", "load", "n_attractors", "safe_basin"]].to_string(index=False))

# 10. Where refining would add replicates for a 0.3-wide interval (nothing computed).
plan = gearsweep.refine(out, target_width=0.3, dry_run=True)
print(plan.cells[["D", "load", "n", "k", "width", "add"]].to_string(index=False))
