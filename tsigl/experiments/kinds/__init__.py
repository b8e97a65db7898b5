"""Each kind of experiment: how it runs its jobs and what its summary (tables, figures, data) holds.

:mod:`.grasp` Skill 1 on every object (no training); :mod:`.training` a method comparison on one task
(learning curves and tables); :mod:`.deploy` trained TSIGL against fixed-gain FTODG on the evaluation
objects; :mod:`.step` one orientation step on the tuna can. Figures come from :mod:`tsigl.viz.plots`,
imported where they are drawn.
"""
