"""The audit's fixed parameters: how many points, which random stream, what counts as
equal, and how long an unforeseen symbolic check may run. Every output of the audit is a
function of these (and of the transcriptions): changing one changes audit.json."""

from __future__ import annotations

SOURCE = "Notes on Various Errors and Jacobian Derivations for SLAM"
SAMPLES = 50
SEED = 20240402                 # the notes' date; any fixed value keeps the output stable
MATCH_TOL = 1e-9                # relative: |a − b| ≤ tol·(1 + |b|) counts as equal
MISMATCH_TOL = 1e-6             # above: different; between the two: inconclusive
NUMERIC_ONLY_SAMPLES = 400      # points for a formula whose symbolic check is skipped
FALLBACK_SECONDS = 5.0          # sympy.simplify budget, only for unforeseen functions
