"""A stand-in sequence stream from the analytic single-scattering model (test fixture, fallback data).

The model is trained on sequences spliced from site libraries of rendered
frames (the synthesizer, ``synth.SequenceStream``). Tests, benchmarks and a
library-less smoke run need sequences in the same format without a
library; this module makes them from the closed forms instead:

1. a random place and day: latitude uniform on the sphere within
   ``lat_limit_deg`` (:func:`physics.sampling.sample_latlon_box`), a day of
   ``year``; polar days and nights are redrawn;
2. the day's 64-sample sun trajectory (:func:`physics.trajectory.sun_trajectory`,
   full or random partial arc);
3. every frame rendered by :func:`physics.single_scattering.single_scattering_stokes`
   at its true sun elevation, a random camera heading and a random water
   of ``scenes/`` (mixed within a sequence, as the synthesizer mixes
   library frames), plus Gaussian noise on S1, S2;
4. Stokes → "aop3" (cos 2θ, sin 2θ, DoLP) with :func:`physics.stokes.aop_deg`
   and :func:`physics.stokes.dolp`, zero outside the image circle.

The dicts it yields follow the synthesized-sequence interface (frames,
utc_s, mask, elevation_deg, lat, lon, day_of_year, site_index, world_id,
seed). It knows nothing of multiple scattering or skylight: a model
trained on it alone learns the single-scattering world only.
"""

from __future__ import annotations

import dataclasses
from typing import Iterator

import numpy as np



@dataclasses.dataclass(frozen=True)
class AnalyticStreamConfig:
    """What the analytic stand-in draws.

    ``waters`` are ``scenes/`` water names mixed frame by frame;
    ``noise`` is the 1-σ Gaussian noise on S1 and S2 relative to S0.
    """

    n_frames: int = 64
    image_size: int = 64
    year: int = 2025
    lat_limit_deg: float = 60.0
    waters: tuple[str, ...] = ("clear", "coastal", "turbid")
    noise: float = 0.02
    partial_fraction: float = 0.0   # share of sequences drawn on a random partial arc


def _water_params(name: str) -> dict:
    from scenes import load_water

    w = load_water(name)
    return dict(n_water=w.n_water, particle_fraction=w.particle_fraction, particle_g=w.g,
                particle_p_max=w.p_max, depolarization=w.depolarization)


def aop3_from_stokes_analytic(stokes: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Stokes ``[..., H, W, 4]`` → aop3 ``[..., 3, H, W]`` float32, zero outside ``inside`` [H, W]."""
    from physics.stokes import aop_deg, dolp

    th = np.radians(np.asarray(aop_deg(stokes), dtype=np.float64))
    p = np.asarray(dolp(stokes), dtype=np.float64)
    defined = inside & (p > 0)
    out = np.stack([np.cos(2 * th), np.sin(2 * th), p], axis=-3)
    return np.where(defined[..., None, :, :], out, 0.0).astype(np.float32)


class AnalyticSequenceStream:
    """Infinite deterministic streams of analytic sequences (``iter_stream`` as ``synth.SequenceStream``)."""

    def __init__(self, config: AnalyticStreamConfig = AnalyticStreamConfig(), seed: int = 0):
        from physics.fisheye import FisheyeCamera
        from physics.single_scattering import image_circle_mask

        self.config = config
        self.seed = int(seed)
        self.camera = FisheyeCamera.square(config.image_size)
        self._inside = np.asarray(image_circle_mask(self.camera))
        self._waters = [_water_params(w) for w in config.waters]

    def sequence(self, rng: np.random.Generator, seed: int) -> dict:
        """One sequence dict drawn with ``rng``."""
        from physics.sampling import sample_latlon_box
        from physics.single_scattering import single_scattering_stokes
        from physics.trajectory import sun_trajectory

        c = self.config
        while True:
            lat, lon = sample_latlon_box(1, rng, -c.lat_limit_deg, c.lat_limit_deg, -180.0, 180.0)
            lat, lon = float(np.ravel(lat)[0]), float(np.ravel(lon)[0])
            day = np.datetime64(f"{c.year}-01-01") + np.timedelta64(int(rng.integers(0, 365)), "D")
            arc = "random" if rng.uniform() < c.partial_fraction else "full"
            tr = sun_trajectory(lat, lon, str(day), n_samples=c.n_frames, arc=arc, rng=rng)
            if str(np.ravel(tr.kind)[0]) == "normal":
                break
        elev = np.asarray(tr.elevation_deg, dtype=np.float64).reshape(-1)
        az = np.asarray(tr.azimuth_deg, dtype=np.float64).reshape(-1)
        utc_s = np.asarray(tr.times).reshape(-1).astype("datetime64[ns]").astype(np.int64) / 1e9
        heading = rng.uniform(0.0, 360.0, elev.size)
        pick = rng.integers(0, len(self._waters), elev.size)
        # Per-frame water parameters in one call: one compiled shape per sequence length.
        water = {k: np.array([self._waters[i][k] for i in pick]) for k in self._waters[0]}
        render_elev = np.clip(elev, 0.5, 90.0)  # the model needs a sun above the horizon
        S = np.array(single_scattering_stokes(render_elev, (az - heading) % 360.0, self.camera, **water),
                     dtype=np.float64)
        S[..., 1:3] += c.noise * S[..., :1] * rng.standard_normal(S[..., 1:3].shape)
        frames = aop3_from_stokes_analytic(S, self._inside)
        t0 = np.datetime64(tr.times.reshape(-1)[0], "D")
        doy = float((tr.times.reshape(-1)[0] - np.datetime64(str(t0)[:4] + "-01-01")) / np.timedelta64(1, "D"))
        return {"frames": frames, "utc_s": utc_s, "mask": np.ones(elev.size, bool),
                "elevation_deg": elev.astype(np.float32), "lat": lat, "lon": lon, "day_of_year": doy,
                "site_index": pick.astype(np.int16), "world_id": np.full(elev.size, -1, np.int32),
                "seed": int(seed)}

    def iter_stream(self, rank: int = 0, world_size: int = 1, worker: int = 0,
                    num_workers: int = 1) -> Iterator[dict]:
        """Infinite iterator; every (rank, worker) pair draws a distinct deterministic stream."""
        ss = np.random.SeedSequence([self.seed, int(rank), int(world_size), int(worker), int(num_workers)])
        rng = np.random.default_rng(ss)
        k = 0
        while True:
            yield self.sequence(rng, seed=int(ss.generate_state(1)[0]) + k)
            k += 1


__all__ = ["AnalyticStreamConfig", "AnalyticSequenceStream", "aop3_from_stokes_analytic"]
