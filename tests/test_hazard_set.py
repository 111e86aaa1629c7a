"""HazardSet, the arrays the controller hands the arbiter: a sequence of the same Hazards, in order, and
the arbiter's nearest-in-corridor on it equal to the per-object definition it replaced."""

from __future__ import annotations

import numpy as np
import pytest

from classic.arbitration.arbiter import in_corridor, near_for, nearest_in_corridor
from classic.arbitration.conf import ArbiterConf
from classic.perception.scanner import ScannerGeometry
from classic.types import Hazard, HazardSet

CONF, GEOM = ArbiterConf(), ScannerGeometry()


def _random_hazards(rng, n, nan=True):
    """Random hazards; with ``nan`` a few at x NaN (an unknown reading), which no corridor includes."""
    out = []
    for _ in range(n):
        x = float(rng.choice([1.0, np.nan if nan else 0.0])) if rng.random() < 0.1 else rng.uniform(-1, 3)
        y = rng.uniform(-1.5, 1.5)
        half = 0.0 if rng.random() < 0.5 else rng.uniform(0.0, 0.6)
        kind = "negative" if rng.random() < 0.5 else "positive"
        out.append(Hazard(kind, x, y, y - half, y + half, bool(rng.random() < 0.5), int(rng.integers(-1, 2))))
    return tuple(out)


def test_a_hazard_set_is_the_sequence_of_its_hazards_in_order():
    hz = _random_hazards(np.random.default_rng(0), 25, nan=False)  # (NaN != NaN)
    s = HazardSet.of(hz)
    assert len(s) == 25 and tuple(s) == hz and s == hz and list(s) == list(hz)
    assert s[3] == hz[3] and s[-1] == hz[-1] and s[2:5] == hz[2:5]
    with pytest.raises(IndexError):
        s[25]
    both = HazardSet.concat(hz[:10], HazardSet.of(hz[10:]))
    assert both == hz and HazardSet.concat(s) is s
    empty = HazardSet.points(True, (), (), True, ())
    assert not empty and empty == () and HazardSet.concat(empty, hz) == hz


def test_point_hazards_have_their_point_as_extent():
    s = HazardSet.points(True, [1.0, 2.0], [0.5, -0.25], True, [1, -1])
    assert tuple(s) == (
        Hazard("negative", 1.0, 0.5, 0.5, 0.5, True, 1),
        Hazard("negative", 2.0, -0.25, -0.25, -0.25, True, -1),
    )


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("near_only", [False, True])
def test_nearest_in_corridor_equals_the_per_hazard_definition(seed, near_only):
    rng = np.random.default_rng(seed)
    for _ in range(40):
        hz = _random_hazards(rng, int(rng.integers(0, 30)))
        ahead = [h for h in hz if in_corridor(h, GEOM, CONF) and (not near_only or h.x_m <= near_for(h, CONF, GEOM))]
        want = min(ahead, key=lambda h: h.x_m) if ahead else None
        assert nearest_in_corridor(HazardSet.of(hz), GEOM, CONF, near_only) == want
        assert nearest_in_corridor(hz, GEOM, CONF, near_only) == want
