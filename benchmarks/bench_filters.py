"""Skill-2 control steps under each gain filter, as ratios to TSIGL's; prints ``tsigl.bench.filters.run()``."""
import json

from tsigl.bench.filters import run

print(json.dumps(run(), indent=2))
