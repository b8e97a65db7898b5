"""Exact CBF-QP solver vs a DAQP loop; prints the JSON of ``tsigl.bench.cbf.run()``."""
import json

from tsigl.bench.cbf import run

print(json.dumps(run(), indent=2))
