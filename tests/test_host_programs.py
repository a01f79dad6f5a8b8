"""Functions that host code calls compile one XLA program per call signature, not one per operation.

A fresh ``polargeo locate`` process builds, or reads back from JAX's
persistent compilation cache, every program it runs, and an eager
``jax.numpy`` operation is a program of its own: before these functions
were compiled whole, a warm call read 155 programs from the cache, most of
them single operations of the ephemeris, the geodesy, the fisheye grid and
the robust model's per-round sky mix (``bench/inversion.py`` prints the
count). Each case is called at a shape no other test uses, so its
compilations are counted from nothing; the count would be ten or more for
any of them run eagerly.
"""

from __future__ import annotations

import contextlib

import jax
import numpy as np
import pytest

#: The event JAX records around each backend compilation (jax/_src/dispatch.py, BACKEND_COMPILE_EVENT).
COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"


@contextlib.contextmanager
def counted_compilations():
    names = []

    def listener(event, duration, **kwargs):
        if event == COMPILE_EVENT:
            names.append(kwargs.get("fun_name", "?"))

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield names
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


def _sun_position():
    from physics.ephemeris import sun_position

    utc = np.datetime64("2025-06-01T12:00", "ns") + np.arange(37) * np.timedelta64(600, "s")
    return lambda: sun_position(utc, 27.76, -82.6)


def _km_per_degree():
    from physics.geodesy import km_per_degree

    lat = np.linspace(-80.0, 80.0, 41)
    return lambda: km_per_degree(lat)


def _pixel_polar():
    from physics.fisheye import FisheyeCamera, pixel_polar

    cam = FisheyeCamera.square(19)
    return lambda: pixel_polar(cam, (0.25, -0.25))


def _combined_sky():
    from inversion.robust_model import NUISANCES, PRIOR_CENTRE, TABLE_COMPONENTS, _unbounded, combined_sky

    # The inputs are staged first (a host array handed to jnp.asarray is a program of its own).
    t = jax.device_put(_unbounded([PRIOR_CENTRE[k] for k in NUISANCES]))
    sky = jax.device_put(np.ones((3, 5, 7, TABLE_COMPONENTS, 3)))     # any table of the model's components
    return lambda: combined_sky(t, sky)


@pytest.mark.parametrize("call", [_sun_position, _km_per_degree, _pixel_polar, _combined_sky],
                         ids=lambda f: f.__name__.lstrip("_"))
def test_a_host_call_compiles_one_program(call):
    run = call()
    with counted_compilations() as names:
        jax.block_until_ready(run())
    assert len(names) == 1, names
    with counted_compilations() as again:     # and the same call again compiles nothing
        jax.block_until_ready(run())
    assert again == []


def test_to_device_stages_a_host_array_without_a_program():
    from inversion.compiled import to_device

    host = np.arange(23.0)
    with counted_compilations() as names:
        a = to_device(host, np.float32)
        b = to_device(host > 4)
    assert names == []
    assert a.dtype == np.float32 and b.dtype == bool
    np.testing.assert_array_equal(np.asarray(a), host.astype(np.float32))
