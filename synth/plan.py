"""The paper's splice planner: where, when, and which library frame for every time step.

Aghajanzadeh et al., "Global Underwater Geolocation from Time-Lapse
Polarization Imagery", section 3.1, step by step:

1. target locations uniform by area over the globe or a region (Arvo's
   area-preserving sampler, :mod:`physics.sampling`);
2. days: the year in four-day bins, one random day from each bin, for every
   location (:func:`physics.sampling.sample_days`);
3. the sun's trajectory that day, stratified to 64 evenly spaced samples
   over the daylight span, or over a partial arc (morning, afternoon, a
   random sub-span) to train robustness to partial coverage
   (:func:`physics.trajectory.sun_trajectory`; the samples are evaluated
   exactly at their times, which the paper reads off a one-minute curve);
4. for every sample, the five library frames nearest in sun elevation and a
   uniform pick among them; frames therefore mix sites and worlds;
5. a uniform random in-plane rotation of every frame (its heading).

Samples whose nearest library frame is further than ``max_gap_deg`` in
elevation are masked (the library does not cover them), or raise a
one-line error naming the elevations when ``on_gap = "error"``. Frames of
excluded (held-out) sites are removed from the pool before any search, so
they can never be chosen.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from formats import InputError
from physics.sampling import sample_days, sample_globe, sample_latlon_box
from physics.trajectory import sun_trajectory

__all__ = ["SynthConfig", "FramePool", "Plan", "plan_block", "UNIX_EPOCH"]

UNIX_EPOCH = np.datetime64("1970-01-01T00:00:00", "ns")


@dataclasses.dataclass(frozen=True)
class SynthConfig:
    """What the synthesizer draws (defaults follow the paper).

    Attributes
    ----------
    n_samples : int
        Samples per sequence (64).
    n_nearest : int
        Uniform pick among this many elevation-nearest frames (5).
    year, bin_days : int
        Calendar year of the days and the day-bin length (4).
    region : tuple or None
        (lat_min, lat_max, lon_min, lon_max) [°], or None for the globe.
    arcs, arc_weights : tuple
        Daylight coverage kinds (:data:`physics.trajectory.ARCS`) and their probabilities.
    min_arc_fraction : float
        Shortest random sub-span as a fraction of the daylight span.
    exclude_sites : tuple of str
        Held-out sites: none of their frames is ever used.
    max_gap_deg : float
        Largest |library elevation − target| accepted [°]; beyond it the sample is masked.
    on_gap : str
        ``"mask"`` or ``"error"`` when a sample has no frame within ``max_gap_deg``.
    min_present : int
        Sequences with fewer present samples are dropped (redrawn).
    dropout : float
        Probability that a present frame is dropped (mask False).
    rotate : bool
        Apply the random in-plane rotation.
    rotation_step_deg : float
        Rotations are uniform on a grid of this step [°] (a 1° grid keeps the
        resampling tables cached; the rotation is random either way).
    locations_per_block : int
        Locations planned together (each gives one sequence per day bin).
    """

    n_samples: int = 64
    n_nearest: int = 5
    year: int = 2025
    bin_days: int = 4
    region: tuple[float, float, float, float] | None = None
    arcs: tuple[str, ...] = ("full", "morning", "afternoon", "random")
    arc_weights: tuple[float, ...] = (0.6, 0.15, 0.15, 0.1)
    min_arc_fraction: float = 0.25
    exclude_sites: tuple[str, ...] = ()
    max_gap_deg: float = 1.0
    on_gap: str = "mask"
    min_present: int = 32
    dropout: float = 0.0
    rotate: bool = True
    rotation_step_deg: float = 1.0
    locations_per_block: int = 8

    def __post_init__(self):
        if self.n_samples < 2 or self.n_nearest < 1:
            raise InputError("synth config", f"n_samples must be >= 2 and n_nearest >= 1 "
                                             f"(got {self.n_samples}, {self.n_nearest})")
        if len(self.arcs) != len(self.arc_weights) or min(self.arc_weights) < 0 or sum(self.arc_weights) <= 0:
            raise InputError("synth config", "arcs and arc_weights must match and weights be >= 0")
        if self.on_gap not in ("mask", "error"):
            raise InputError("synth config", f"on_gap must be 'mask' or 'error' (got {self.on_gap!r})")
        if not 0.0 <= self.dropout < 1.0:
            raise InputError("synth config", f"dropout must be in [0, 1) (got {self.dropout})")
        if not 1 <= self.min_present <= self.n_samples:
            raise InputError("synth config", f"min_present must be in [1, n_samples] (got {self.min_present})")
        if self.region is not None and len(self.region) != 4:
            raise InputError("--region", "give lat_min, lat_max, lon_min, lon_max [°]")


class FramePool:
    """The frames the synthesizer may use: every library's frames minus the excluded sites.

    Parameters
    ----------
    libraries : list of formats.library.Library
    exclude_sites : sequence of str
        Site names whose frames are removed (unknown names are an error).

    Attributes
    ----------
    sites : list of str
        Union of the libraries' sites; ``site_index`` values index it.
    site_index, world_id, library, local : numpy.ndarray [N]
        Per global frame: its site, its world (offset per library so ids are
        unique; −1 unknown), which library and which frame in it.
    elevation_deg : numpy.ndarray [N]
    allowed : numpy.ndarray of int64
        Global indices of the usable frames, sorted by elevation.
    """

    def __init__(self, libraries, exclude_sites=()):
        if not libraries:
            raise InputError("--library", "no library given", "pass at least one library file")
        self.libraries = list(libraries)
        self.sites: list[str] = []
        for lib in self.libraries:
            self.sites += [s for s in lib.sites if s not in self.sites]
        unknown = [s for s in exclude_sites if s not in self.sites]
        if unknown:
            raise InputError("--exclude-sites", f"unknown site(s) {', '.join(unknown)}",
                             f"the libraries hold: {', '.join(self.sites)}")
        parts = {k: [] for k in ("site_index", "world_id", "library", "local", "elevation_deg")}
        w_off = 0
        for j, lib in enumerate(self.libraries):
            remap = np.array([self.sites.index(s) for s in lib.sites], dtype=np.int16)
            n = lib.n_frames
            parts["site_index"].append(remap[lib.meta["site_index"]] if n else np.zeros(0, np.int16))
            ids = lib.meta["world_id"].astype(np.int32)
            parts["world_id"].append(np.where(ids >= 0, ids + w_off, -1).astype(np.int32))
            parts["library"].append(np.full(n, j, dtype=np.int16))
            parts["local"].append(np.arange(n, dtype=np.int64))
            parts["elevation_deg"].append(lib.meta["sun_elevation_deg"].astype(np.float64))
            w_off += len(lib.worlds)
        for k, v in parts.items():
            setattr(self, k, np.concatenate(v))
        excluded = np.array([self.sites.index(s) for s in exclude_sites], dtype=np.int16)
        usable = ~np.isin(self.site_index, excluded) & np.isfinite(self.elevation_deg)
        idx = np.nonzero(usable)[0]
        if len(idx) == 0:
            raise InputError("--exclude-sites", "excluding these sites leaves no library frame",
                             "exclude fewer sites or add a library")
        order = np.argsort(self.elevation_deg[idx], kind="stable")
        self.allowed = idx[order]
        self._sorted_el = self.elevation_deg[self.allowed]
        self.exclude_sites = tuple(exclude_sites)

    def subset(self, fraction: float, rng: np.random.Generator) -> "FramePool":
        """A pool with a random ``fraction`` of the usable frames (library-density studies)."""
        keep = np.sort(rng.choice(len(self.allowed), max(1, int(round(fraction * len(self.allowed)))),
                                  replace=False))
        other = object.__new__(FramePool)
        other.__dict__.update(self.__dict__)
        other.allowed = self.allowed[keep]
        other._sorted_el = self._sorted_el[keep]
        return other

    @property
    def elevation_range(self) -> tuple[float, float]:
        return float(self._sorted_el[0]), float(self._sorted_el[-1])

    def nearest(self, target_deg, rng: np.random.Generator, k: int = 5):
        """Uniform pick among the ``k`` usable frames nearest in elevation to each target.

        Returns
        -------
        index : numpy.ndarray of int64, shape of ``target_deg``
            Global frame index (always an allowed frame).
        gap_deg : numpy.ndarray
            |nearest usable elevation − target| [°] (the pick is within the k nearest).
        """
        t = np.asarray(target_deg, dtype=np.float64)
        flat = t.ravel()
        e = self._sorted_el
        n = len(e)
        k = min(int(k), n)
        pos = np.searchsorted(e, flat)
        # In a sorted array the k nearest values are a contiguous run [a, a + k); its start is
        # the smallest a with t − e[a] <= e[a + k] − t (binary search over the k + 1 candidates).
        lo = np.clip(pos - k, 0, n - k)
        hi = np.clip(pos, 0, n - k)
        while True:
            open_ = lo < hi
            if not open_.any():
                break
            mid = (lo + hi) // 2
            right = np.minimum(mid + k, n - 1)
            move = (flat - e[mid] > e[right] - flat) & (mid + k < n)
            lo = np.where(open_ & move, mid + 1, lo)
            hi = np.where(open_ & ~move, mid, hi)
        chosen = self.allowed[lo + rng.integers(0, k, len(flat))]
        below = np.abs(flat - e[np.clip(pos - 1, 0, n - 1)])
        above = np.abs(e[np.clip(pos, 0, n - 1)] - flat)
        return chosen.reshape(t.shape), np.minimum(below, above).reshape(t.shape)

    def read(self, index) -> np.ndarray:
        """aop3 frames float32 [k, 3, H, W] for global indices."""
        index = np.asarray(index, dtype=np.int64)
        lib = self.library[index]
        out = None
        for j in np.unique(lib):
            sel = np.nonzero(lib == j)[0]
            fr = self.libraries[int(j)].read_frames(self.local[index[sel]])
            if out is None:
                out = np.zeros((len(index),) + fr.shape[1:], dtype=np.float32)
            out[sel] = fr
        if out is None:
            lib0 = self.libraries[0]
            out = np.zeros((0, 3, lib0.height, lib0.width), dtype=np.float32)
        return out


@dataclasses.dataclass
class Plan:
    """Planned sequences, one row each (``S`` rows, ``T`` samples).

    Attributes
    ----------
    lat, lon, day_of_year : numpy.ndarray [S]
    utc_s, elevation_deg, rotation_deg : numpy.ndarray [S, T]
    frame : numpy.ndarray of int64 [S, T]
        Global frame index into the pool, −1 where masked.
    mask : numpy.ndarray of bool [S, T]
    gap_deg : numpy.ndarray [S, T]
        |nearest library elevation − target| [°].
    arc : numpy.ndarray of str [S]
    """

    lat: np.ndarray
    lon: np.ndarray
    day_of_year: np.ndarray
    utc_s: np.ndarray
    elevation_deg: np.ndarray
    rotation_deg: np.ndarray
    frame: np.ndarray
    mask: np.ndarray
    gap_deg: np.ndarray
    arc: np.ndarray

    def __len__(self) -> int:
        return len(self.lat)


def _locations(config: SynthConfig, rng, n):
    if config.region is None:
        return sample_globe(n, rng)
    return sample_latlon_box(n, rng, *map(float, config.region))


def plan_block(pool: FramePool, config: SynthConfig, rng: np.random.Generator,
               n_locations: int | None = None) -> Plan:
    """Plan the sequences of ``n_locations`` locations × every day bin (module docstring).

    Polar nights and sequences with fewer than ``config.min_present`` covered
    samples are dropped. With ``on_gap = "error"`` a sample without a library
    frame within ``max_gap_deg`` raises :class:`formats.InputError`.
    """
    n_loc = int(n_locations or config.locations_per_block)
    lat, lon = _locations(config, rng, n_loc)
    days = sample_days(config.year, rng, config.bin_days, n_draws=n_loc)       # [L, B]
    lat2 = np.repeat(lat, days.shape[1])
    lon2 = np.repeat(lon, days.shape[1])
    days = days.ravel()
    w = np.asarray(config.arc_weights, dtype=float)
    arcs = np.asarray(config.arcs)[rng.choice(len(config.arcs), size=len(days), p=w / w.sum())]
    traj = sun_trajectory(lat2, lon2, days, int(config.n_samples), arc=arcs, rng=rng,
                          min_fraction=config.min_arc_fraction)
    keep = traj.kind != "polar_night"
    el = np.asarray(traj.elevation_deg[keep], dtype=np.float64)
    times = traj.times[keep]
    frame, gap = pool.nearest(el, rng, config.n_nearest)
    covered = (gap <= config.max_gap_deg) & (el > 0.0)
    if config.on_gap == "error" and not covered[el > 0].all():
        bad = np.unique(np.round(el[~covered & (el > 0)], 1))
        lo, hi = pool.elevation_range
        shown = ", ".join(f"{b:g}°" for b in bad[:8]) + (f" and {len(bad) - 8} more" if len(bad) > 8 else "")
        raise InputError("library", f"no frame within {config.max_gap_deg:g}° of the requested sun "
                                    f"elevation(s) {shown} (library covers {lo:.1f}°–{hi:.1f}°)",
                         "add frames at those elevations, raise max_gap_deg, or use on_gap='mask'")
    mask = covered
    if config.dropout > 0:
        mask &= rng.random(mask.shape) >= config.dropout
    n_rot = max(1, int(round(360.0 / config.rotation_step_deg)))
    rotation = (rng.integers(0, n_rot, el.shape) * (360.0 / n_rot) if config.rotate else np.zeros(el.shape))
    good = mask.sum(axis=1) >= config.min_present
    noon = traj.daylight.solar_noon[keep][good]
    year0 = np.datetime64(f"{int(config.year):04d}-01-01", "ns")
    doy = np.clip(((noon - year0) / np.timedelta64(1, "s")) / 86400.0, 0.0, 366.0 - 1e-9)
    utc_s = ((times[good] - UNIX_EPOCH) / np.timedelta64(1, "ns")) * 1e-9
    return Plan(lat=lat2[keep][good], lon=lon2[keep][good], day_of_year=doy, utc_s=utc_s,
                elevation_deg=el[good], rotation_deg=rotation[good],
                frame=np.where(mask[good], frame[good], -1), mask=mask[good], gap_deg=gap[good],
                arc=arcs[keep][good])
