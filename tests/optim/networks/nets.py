"""Networks the network tests share: a tracker network and its measured versions."""

from __future__ import annotations

import numpy as np

from caldoe.optim.instruments.polar import at960
from caldoe.optim.networks.layout import layout_of, linearize
from caldoe.optim.networks.model import Network, Observation, ScaleBar, Station, Target

#: A Leica AT960-like tracker, its MPE read as "typical = MPE / 2".
TRACKER = at960("typical_half")
ALL = frozenset({"X", "Y", "Z", "omega", "phi", "kappa"})
#: A 1" total station with a 1 mm + 1.5 ppm distance meter, as a network request gives it.
TOTAL_STATION = {
    "kind": "total_station",
    "hz_arcsec": 1.0,
    "v_arcsec": 1.0,
    "distribution": "normal",
    "distance": {"a_mm": 1.0, "b_ppm": 1.5},
}


def tracker_network(
    n_targets: int = 8, seed: int = 1, free: bool = False, bars: bool = True
) -> Network:
    """Three levelled tracker stations around targets in a 3 x 3 m cell; the first station
    is the datum (fixed), or none is (``free``)."""
    rng = np.random.default_rng(seed)
    first = frozenset({"omega", "phi"}) if free else ALL
    stations = (
        Station("S1", TRACKER, (0.0, 0.0, 0.0, 0.0, 0.0, 0.1), first),
        Station("S2", TRACKER, (4000.0, 0.0, 100.0, 0.0, 0.0, 2.0)),
        Station("S3", TRACKER, (2000.0, 3500.0, -50.0, 0.0, 0.0, -1.5)),
    )
    pts = rng.uniform([500, 500, -500], [3500, 3000, 800], (n_targets, 3))
    targets = tuple(Target(f"T{i}", tuple(p)) for i, p in enumerate(pts))
    obs = tuple(
        Observation(s.name, t.name, k) for s in stations for t in targets for k in ("hz", "v", "d")
    )
    scale = (ScaleBar("B1", "T0", "T1", 0.005),) if bars else ()
    return Network(stations, targets, obs, scale)


def exact_readings(net: Network) -> np.ndarray:
    lay = layout_of(net)
    return linearize(net, lay, net.station_poses(), net.target_positions()).computed


def measured(net: Network, values: np.ndarray) -> Network:
    """``net`` with the readings ``values`` (observations, then scale bars)."""
    n = len(net.observations)
    obs = tuple(
        Observation(o.station, o.target, o.kind, float(values[i]), o.std)
        for i, o in enumerate(net.observations)
    )
    bars = tuple(
        ScaleBar(b.name, b.target_a, b.target_b, b.std_mm, float(values[n + j]))
        for j, b in enumerate(net.scale_bars)
    )
    return Network(net.stations, net.targets, obs, bars, net.datum)
