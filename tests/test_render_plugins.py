"""The Mitsuba plugins: drjit twins against physics/, sampling against eval (χ²), sensor mapping."""

import math

import numpy as np
import pytest

from render.mitsuba_setup import setup_mitsuba

setup_mitsuba()

import drjit as dr  # noqa: E402
import mitsuba as mi  # noqa: E402

from physics import scattering  # noqa: E402
from physics.fisheye import FisheyeCamera, azimuth_from_image_phi, pixel_polar  # noqa: E402
from physics.fresnel import transmission_mueller  # noqa: E402
from physics.stokes import rotate_stokes  # noqa: E402
from render.plugins import _mueller  # noqa: E402
from physics import refracted_sun  # noqa: E402

MU = np.linspace(-1.0, 1.0, 41)


def _np(x):
    return np.asarray(x, dtype=float)


# --- twins of physics/scattering (one source of truth) ---------------------------------------

@pytest.mark.parametrize("rho", [0.0, scattering.WATER_DEPOLARIZATION, 0.3])
def test_rayleigh_twin_matches_physics(rho):
    p11, p12, p22, p33, p44 = (_np(e) for e in _mueller.rayleigh_elements(mi.Float(MU), rho))
    M = np.asarray(scattering.rayleigh_mueller_cos(MU, rho))
    for got, (i, j) in zip((p11, p12, p22, p33, p44), ((0, 0), (0, 1), (1, 1), (2, 2), (3, 3))):
        np.testing.assert_allclose(got, M[:, i, j], rtol=2e-6, atol=1e-9)


@pytest.mark.parametrize("f,g,pmax,rho", [(1.0, 0.92, 0.5, 0.0), (0.7, 0.5, 0.3, 0.039), (0.0, 0.8, 0.5, 0.1)])
def test_water_twin_matches_physics(f, g, pmax, rho):
    got = [_np(e) for e in _mueller.water_elements(mi.Float(MU), f, g, pmax, rho)]
    M = np.asarray(scattering.water_mueller_cos(MU, f, g, pmax, rho))
    for e, (i, j) in zip(got, ((0, 0), (0, 1), (1, 1), (2, 2), (3, 3))):
        np.testing.assert_allclose(e, M[:, i, j], rtol=3e-5, atol=1e-8)
    np.testing.assert_allclose(_np(_mueller.henyey_greenstein(mi.Float(MU), g)),
                               np.asarray(scattering.henyey_greenstein(MU, g)), rtol=3e-5)


def _plugin(kind, **params):
    return mi.load_dict({"type": kind, **params})


def _eval_world(phase, wi, wo):
    mei = dr.zeros(mi.MediumInteraction3f, 1)
    mei.wi = mi.Vector3f(wi)
    mei.sh_frame = mi.Frame3f(mei.wi)
    M, pdf = phase.eval_pdf(mi.PhaseFunctionContext(), mei, mi.Vector3f(wo))
    return np.array([[M[i][j][0][0] for j in range(4)] for i in range(4)]), float(pdf[0])


def _basis(k):
    b = _np(mi.mueller.stokes_basis(mi.Vector3f(k))).reshape(3)
    return b, np.cross(k, b)


def _angle(x_new, x_old, y_old):
    """ψ of a new first axis measured from x_old toward y_old [°] (physics.stokes.rotate_stokes)."""
    return math.degrees(math.atan2(np.dot(x_new, y_old), np.dot(x_new, x_old)))


@pytest.mark.parametrize("kind,params", [("rayleigh_pol", {"depolarization": 0.039}),
                                         ("particle_pol", {"particle_fraction": 0.8, "g": 0.7, "p_max": 0.6,
                                                           "depolarization": 0.039})])
def test_world_basis_matrix_is_the_physics_matrix_in_the_scattering_plane(kind, params):
    # Independent route: Mitsuba basis → scattering-plane basis (physics/scattering docstring:
    # e_⊥ ∝ k_in × k_out, e_∥ = e_⊥ × k) → physics matrix → Mitsuba basis of the outgoing beam.
    phase = _plugin(kind, **params)
    rng = np.random.default_rng(3)
    for _ in range(5):
        wi, wo = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        Mw, pdf = _eval_world(phase, wi, wo)
        k_in, k_out = -wo, wi
        mu = float(np.dot(k_in, k_out))
        if kind == "rayleigh_pol":
            M = np.asarray(scattering.rayleigh_mueller_cos(mu, params["depolarization"]))
        else:
            M = np.asarray(scattering.water_mueller_cos(mu, params["particle_fraction"], params["g"],
                                                        params["p_max"], params["depolarization"]))
        n = np.cross(k_in, k_out)
        n /= np.linalg.norm(n)
        bi, ci = _basis(k_in)
        bo, co = _basis(k_out)
        S_in = np.array([1.0, 0.3, -0.5, 0.2])
        S = np.asarray(rotate_stokes(S_in, _angle(np.cross(n, k_in), bi, ci)))
        S = M @ S
        par_out = np.cross(n, k_out)
        S = np.asarray(rotate_stokes(S, _angle(bo, par_out, np.cross(k_out, par_out))))
        np.testing.assert_allclose(Mw @ S_in, S, rtol=1e-4, atol=1e-6)
        assert pdf == pytest.approx(M[0, 0], rel=1e-5)


def test_rayleigh_light_is_polarized_perpendicular_to_the_scattering_plane():
    # Physical check (Hansen & Travis 1974): at 90° ideal dipoles give DoLP 1, E ⊥ scattering plane.
    phase = _plugin("rayleigh_pol")
    wi = np.array([0.0, 0.0, 1.0])
    wo = np.array([1.0, 0.0, 0.0])          # k_in = −x, k_out = +z: scattering angle 90°
    Mw, _ = _eval_world(phase, wi, wo)
    S = Mw[:, 0]
    assert math.hypot(S[1], S[2]) / S[0] == pytest.approx(1.0, abs=1e-5)
    b, c = _basis(wi)
    aop = 0.5 * math.atan2(S[2], S[1])
    e = math.cos(aop) * b + math.sin(aop) * c
    n = np.cross(-wo, wi)
    assert abs(np.dot(e, n / np.linalg.norm(n))) == pytest.approx(1.0, abs=1e-5)


# --- sampling against eval: χ² (mi.chi2) and sample weights ----------------------------------

PHASES = [
    ("rayleigh_pol", "<float name='depolarization' value='0.0'/>"),
    ("rayleigh_pol", "<float name='depolarization' value='0.3'/>"),
    ("particle_pol", "<float name='particle_fraction' value='1.0'/><float name='g' value='0.7'/>"),
    ("particle_pol", "<float name='particle_fraction' value='0.6'/><float name='g' value='-0.4'/>"
                     "<float name='depolarization' value='0.039'/>"),
    ("particle_pol", "<float name='particle_fraction' value='0.99'/><float name='g' value='0.924'/>"),
]


@pytest.mark.parametrize("kind,xml", PHASES)
def test_phase_sampling_matches_its_pdf_chi2(kind, xml):
    from mitsuba.chi2 import ChiSquareTest, PhaseFunctionAdapter, SphericalDomain

    sample, pdf = PhaseFunctionAdapter(kind, xml, wi=[0.3, -0.2, 0.9327379])
    chi2 = ChiSquareTest(domain=SphericalDomain(), sample_func=sample, pdf_func=pdf,
                         sample_dim=3, sample_count=400_000, res=61, seed=7)
    assert chi2.run(), chi2.messages


@pytest.mark.parametrize("kind,params", [("rayleigh_pol", {}),
                                         ("particle_pol", {"particle_fraction": 0.5, "g": 0.8})])
def test_sample_weight_is_eval_over_pdf(kind, params):
    phase = _plugin(kind, **params)
    n = 256
    rng = np.random.default_rng(11)
    mei = dr.zeros(mi.MediumInteraction3f, n)
    mei.wi = mi.Vector3f(0.0, 0.6, 0.8)
    mei.sh_frame = mi.Frame3f(mei.wi)
    u = rng.random((3, n))
    ctx = mi.PhaseFunctionContext()
    wo, w, pdf = phase.sample(ctx, mei, mi.Float(u[0]), mi.Point2f(u[1], u[2]))
    M, pdf2 = phase.eval_pdf(ctx, mei, wo)
    np.testing.assert_allclose(_np(pdf), _np(pdf2), rtol=1e-4)
    for i in range(4):
        for j in range(4):
            np.testing.assert_allclose(_np(w[i][j][0]) * _np(pdf), _np(M[i][j][0]), rtol=1e-3, atol=1e-6)
    # intensity weight is exactly 1: the sampling is exact for P11
    np.testing.assert_allclose(_np(w[0][0][0]), 1.0, rtol=1e-4)


def test_bad_phase_parameters():
    with pytest.raises(Exception, match="g must be in"):
        _plugin("particle_pol", g=1.0)
    with pytest.raises(Exception, match="depolarization must be in"):
        _plugin("rayleigh_pol", depolarization=0.9)


# --- the refracted sun ----------------------------------------------------------------------

@pytest.mark.parametrize("elevation,azimuth", [(30.0, 0.0), (55.0, 123.0), (89.0, 250.0)])
def test_refracted_sun_matches_snell_and_fresnel(elevation, azimuth):
    sun = refracted_sun(elevation, azimuth, 1.333)
    d = sun["direction"]
    # Snell: sin θi = n sin θt, and the refracted ray keeps the sun's azimuth (it comes from it).
    assert math.sin(math.radians(90 - elevation)) == pytest.approx(1.333 * math.sin(math.radians(sun["theta_t_deg"])))
    assert math.degrees(math.atan2(-d[0], -d[1])) % 360 == pytest.approx(azimuth % 360, abs=1e-4)
    M = np.asarray(transmission_mueller(90 - elevation, 1.0, 1.333))
    assert (sun["t_avg"], sun["t_diff"], sun["t_cross"]) == pytest.approx((M[0, 0], M[0, 1], M[2, 2]), rel=1e-6)
    emitter = mi.load_dict({"type": "fresnel_sun", "direction": d.tolist(), "t_avg": sun["t_avg"],
                            "t_diff": sun["t_diff"], "t_cross": sun["t_cross"]})
    Mw = emitter.fresnel_mueller_world()
    S = np.array([Mw[i][0][0][0] for i in range(4)])
    # The refracted beam is partly p-polarized: its E-field lies in the plane of incidence
    # (Born & Wolf §1.5.3), i.e. the AoP axis is ⊥ the horizontal s axis.
    b, c = _basis(d)
    aop = 0.5 * math.atan2(S[2], S[1])
    e = math.cos(aop) * b + math.sin(aop) * c
    s_axis = np.cross([0, 0, 1.0], d)
    if elevation < 89.9:
        assert abs(np.dot(e, s_axis / np.linalg.norm(s_axis))) < 1e-4
    assert math.hypot(S[1], S[2]) == pytest.approx(abs(M[0, 1]), rel=1e-4)
    assert S[0] == pytest.approx(M[0, 0], rel=1e-6)


def test_sun_below_the_horizon_is_refused():
    with pytest.raises(ValueError, match="below the horizon"):
        refracted_sun(0.0, 10.0)
    with pytest.raises(ValueError, match="below the horizon"):
        refracted_sun(-5.0, 10.0)


# --- the fisheye sensor ----------------------------------------------------------------------

def _sensor(size=9, heading=0.0, fov=185.0):
    return mi.load_dict({"type": "fisheye", "fov": fov, "heading": heading,
                         "film": {"type": "hdrfilm", "width": size, "height": size,
                                  "rfilter": {"type": "box"}}})


@pytest.mark.parametrize("heading", [0.0, 37.0, -120.0])
def test_sensor_rays_follow_pixel_polar(heading):
    size = 9
    sensor = _sensor(size, heading)
    rows, cols = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    pos = mi.Point2f(((cols + 0.5) / size).ravel(), ((rows + 0.5) / size).ravel())
    d, inside = sensor.direction(pos)
    d = _np(d).reshape(3, size, size)
    zen, phi, ins = (np.asarray(a) for a in pixel_polar(FisheyeCamera.square(size)))
    az = np.radians(np.asarray(azimuth_from_image_phi(phi, heading)))
    th = np.radians(zen)
    expect = np.stack([np.sin(th) * np.sin(az), np.sin(th) * np.cos(az), np.cos(th)])
    np.testing.assert_allclose(d, expect, atol=2e-6)
    np.testing.assert_array_equal(np.asarray(inside).reshape(size, size), ins)


def test_image_axes_at_the_centre_are_west_and_north_for_heading_zero():
    # docs/design.md: image-up is the heading's azimuth (North), image right is h − 90° (West).
    sensor = _sensor(heading=0.0)
    x = _np(sensor.image_x_axis(mi.Vector3f(0.0, 0.0, 1.0))).reshape(3)
    np.testing.assert_allclose(x, [-1.0, 0.0, 0.0], atol=1e-6)
    sensor = _sensor(heading=90.0)   # image-up East → image right North
    x = _np(sensor.image_x_axis(mi.Vector3f(0.0, 0.0, 1.0))).reshape(3)
    np.testing.assert_allclose(x, [0.0, 1.0, 0.0], atol=1e-6)


def test_image_axis_is_radial_rotated_by_minus_phi():
    # An E-field along e_θ (radial in the image) has AoP = φ (docs/design.md).
    sensor = _sensor(heading=25.0)
    th, al = math.radians(60.0), math.radians(140.0)
    d = np.array([math.sin(th) * math.sin(al), math.sin(th) * math.cos(al), math.cos(th)])
    x = _np(sensor.image_x_axis(mi.Vector3f(d))).reshape(3)
    e_theta = np.array([math.cos(th) * math.sin(al), math.cos(th) * math.cos(al), -math.sin(th)])
    phi = 90.0 + (140.0 - 25.0)
    w = -d
    y = np.cross(w, x)
    aop = math.degrees(math.atan2(np.dot(e_theta, y), np.dot(e_theta, x)))
    assert (aop - phi + 90) % 180 - 90 == pytest.approx(0.0, abs=1e-4)


def _stokes_of_field(E, k):
    """Stokes (1, cos 2ψ, sin 2ψ, 0) of a unit linear E-field on a ray along k, in Mitsuba's stokes_basis(k)."""
    b = np.array(mi.mueller.stokes_basis(mi.Vector3f(*map(float, k)))).ravel()
    y = np.cross(k, b)
    psi = math.atan2(float(E @ y), float(E @ b))
    return np.array([1.0, math.cos(2 * psi), math.sin(2 * psi), 0.0])


def test_phase_world_basis_matches_dipole_radiation():
    # An ideal Rayleigh scatterer (ρ = 0) radiates E_out ∝ E_in − (E_in·k_out) k_out
    # (Jackson, Classical Electrodynamics, 3rd ed., §10.1). A fully polarized input in
    # world basis stokes_basis(k_in) must give that field in stokes_basis(k_out). This
    # catches basis or handedness errors that unpolarized sunlight cannot see.
    rng = np.random.default_rng(3)
    for _ in range(50):
        k_in, k_out = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        E = np.cross(k_in, rng.normal(size=3))
        E /= np.linalg.norm(E)
        wi, wo = mi.Vector3f(*map(float, k_out)), mi.Vector3f(*map(float, -k_in))
        c = _mueller.cos_scattering_angle(wi, wo)
        M = _mueller.scattering_to_world(_mueller.scattering_matrix(*_mueller.rayleigh_elements(c, 0.0)), wi, wo)
        Mn = np.array([[float(dr.ravel(M[i][j])[0]) for j in range(4)] for i in range(4)])
        S = Mn @ _stokes_of_field(E, k_in)
        Eo = E - (E @ k_out) * k_out
        want = _stokes_of_field(Eo / np.linalg.norm(Eo), k_out)
        np.testing.assert_allclose(S[1:3] / S[0], want[1:3], atol=1e-4)
